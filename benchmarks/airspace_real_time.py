"""Real-time factor of the ``airspace.step.<n>`` bench scenarios (risk-mpc).

    python benchmarks/airspace_real_time.py 100,300,1000 [PLAN_THREADS]

The same scenarios as the bench (2/3 UAVs, 1/3 manned, 30 aircraft per 100 km², 40 s
simulated, seed 0): prints one JSON object per n with the real-time factor (simulated
seconds per wall second), the wall time, the median step and the mean step after the
first 10 s (when the 1 Hz assessments run), in ms. PLAN_THREADS (default 1): threads
that solve one assessment's plans side by side (``AirspaceSettings.plan_threads``; the
same run whatever the number). Run it on two trees interleaved to compare them.
"""

from __future__ import annotations

import json
import sys
import time

import numpy as np

from muas.benchmarking.cases import AIRSPACE_DENSITY_PER_KM2
from muas.simulation.airspace import AirspaceSettings, fly_airspace
from muas.simulation.airspace_scenario import generate_scenario

SIMULATED_S = 40.0


def main(sizes: list[int], threads: int = 1) -> None:
    result = {}
    for n in sizes:
        n_uavs = max(1, round(2 * n / 3))
        area_km = float(np.sqrt(n / AIRSPACE_DENSITY_PER_KM2))
        scenario = generate_scenario(n_uavs, n - n_uavs, area_km, SIMULATED_S, seed=0)
        started = time.perf_counter()
        settings = AirspaceSettings(plan_threads=threads)
        steps = fly_airspace(scenario, "risk-mpc", settings).step_time_s
        wall = time.perf_counter() - started
        result[n] = {
            "real_time": round(SIMULATED_S / wall, 2),
            "wall_s": round(wall, 1),
            "median_step_ms": round(float(np.median(steps)) * 1e3, 2),
            "mean_step_after_10s_ms": round(float(np.mean(steps[100:])) * 1e3, 1),
        }
    print(json.dumps(result))


if __name__ == "__main__":
    if len(sys.argv) not in (2, 3):
        sys.exit(__doc__)
    main([int(v) for v in sys.argv[1].split(",")], int(sys.argv[2]) if len(sys.argv) == 3 else 1)
