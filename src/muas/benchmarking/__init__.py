"""Benchmarks: named operations timed over repeated runs (``muas bench``).

Names are dotted, stage first, and stable across releases (SPEC §8), e.g.
``data.table.read`` or ``prediction.ekf-lstm.forecast.1``.
"""

from muas.benchmarking.harness import BenchCase, BenchResult, run_benchmarks, time_case

__all__ = ["BenchCase", "BenchResult", "run_benchmarks", "time_case"]
