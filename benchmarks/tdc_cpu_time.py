"""CPU-time medians of the ``risk.tdc*`` bench cases for one source tree.

For comparing two trees on a machine that is busy with other work (wall time
would measure the neighbours): run it on the old and the new tree in turn,
interleaved (old, new, old, new), and compare the medians.

    python benchmarks/tdc_cpu_time.py /path/to/old/tree
    python benchmarks/tdc_cpu_time.py /path/to/new/tree

Prints one JSON object: case name -> median CPU milliseconds per estimate.
"""

from __future__ import annotations

import json
import sys
import time
from collections.abc import Callable
from typing import Any

import numpy as np

CASES = (
    ("risk.tdc.step", 1, 1, "any-pair"),
    ("risk.tdc.joint", 10, 1, "any-pair"),
    ("risk.tdc.step.100", 1, 100, "any-pair"),
    ("risk.tdc-aligned.step", 1, 1, "time-aligned"),
    ("risk.tdc-aligned.joint", 10, 1, "time-aligned"),
)


def _median_ms(operation: Callable[[], Any], repeats: int) -> float:
    for _ in range(3):
        operation()
    times = []
    for _ in range(repeats):
        started = time.process_time()
        operation()
        times.append(time.process_time() - started)
    return float(np.median(times) * 1e3)


def main(tree: str) -> dict[str, float]:
    sys.path.insert(0, f"{tree}/src")
    from muas.benchmarking.cases import _crossing_pairs, _tdc_case
    from muas.risk import TdcEstimator, TdcSettings

    result = {}
    for name, joint_steps, pairs, rule in CASES:
        operation, _ = _tdc_case(name, joint_steps, pairs, rule).setup(False)
        result[name] = _median_ms(operation, 50 if pairs == 1 else 10)
    # The joint as one event on the same crossing (risk-mpc's estimate).
    own, rmse_own, intruder, rmse_intruder = _crossing_pairs(1)
    settings = TdcSettings(joint_steps=10, rule="time-aligned", joint="event")
    estimator, rng = TdcEstimator(settings), np.random.default_rng(0)
    result["risk.tdc-aligned.joint.event"] = _median_ms(
        lambda: estimator.estimate(own, rmse_own, intruder, rmse_intruder, rng), 50
    )
    return result


if __name__ == "__main__":
    print(json.dumps(main(sys.argv[1] if len(sys.argv) > 1 else ".")))
