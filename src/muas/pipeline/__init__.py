"""Whole workflows over the stages: ``muas demo`` end to end, ending in report.html.

The pipeline sits above every stage (data → prediction → risk → control →
safety → simulation → reporting → pipeline → cli): it trains, estimates,
simulates and runs campaigns through their packages' APIs, then hands the
results to :mod:`muas.reporting` to draw and write the page.

Public API::

    from muas.pipeline import DemoSettings, run_demo
    result = run_demo(DemoSettings(out_dir=Path("muas-demo")))
"""

from muas.pipeline.cache import StageCache
from muas.pipeline.demo import STAGES, DemoResult, DemoSettings, run_demo
from muas.pipeline.stages import demo_encounter

__all__ = ["STAGES", "DemoResult", "DemoSettings", "StageCache", "demo_encounter", "run_demo"]
