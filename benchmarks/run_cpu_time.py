"""CPU seconds per run of methods (σ = 2 m).

    python benchmarks/run_cpu_time.py none,mpc,vo-mpc 8
    python benchmarks/run_cpu_time.py none,risk-mpc:blend 100 encounter-model

Default suite (``ctr`` in the loop, the paper's risk): flies encounters 0..N−1 per
method after one warm-up run. ``encounter-model``: the campaign's own tasks of
encounters 0..N−1 with the default loop of ``muas simulate`` (NMAC alerting, the
per-window horizontal and vertical spreads, vertical passes), each run drawing its
encounter as a campaign worker does. Prints one JSON object: method -> mean CPU
seconds per run. Run it on the old and the new tree in turn, interleaved (old, new,
old, new), and compare the medians: the machine is noisy.
"""

from __future__ import annotations

import json
import sys
import time

import numpy as np

from muas.prediction.priors import physical_predictor
from muas.simulation import EncounterSampler, parse_method, simulate


def default_suite(methods: list[str], n: int) -> dict[str, float]:
    sampler, predictor = EncounterSampler(), physical_predictor("ctr")
    encounters = [sampler.draw(i, 0) for i in range(n)]
    result = {}
    for name in methods:
        method = parse_method(name)
        simulate(encounters[0], method, predictor, 2.0, 0)  # compiles, caches
        times = []
        for seed, encounter in enumerate(encounters):
            started = time.process_time()
            simulate(encounter, method, predictor, 2.0, seed)
            times.append(time.process_time() - started)
        result[name] = round(float(np.mean(times)), 4)
    return result


def encounter_model_suite(methods: list[str], n: int) -> dict[str, float]:
    from muas.simulation.campaign import CampaignSettings, make_tasks, run_task
    from muas.simulation.suites import traffic_suite
    from muas.simulation.wiring import nmac_alerting, vertical_passes

    settings = CampaignSettings(
        encounters=n,
        noise_levels=(2.0,),
        methods=tuple(methods),
        simulation=vertical_passes(nmac_alerting(), "cheapest"),
        suite=traffic_suite("encounter-model", None),
    )
    tasks = make_tasks(settings, None)
    run_task(tasks[0])  # compiles, caches
    times: dict[str, list[float]] = {task.method.name: [] for task in tasks}
    for task in tasks:
        started = time.process_time()
        run_task(task)
        times[task.method.name].append(time.process_time() - started)
    return {name: round(float(np.mean(t)), 4) for name, t in times.items()}


def main(methods: list[str], n: int, suite: str) -> None:
    if suite == "default":
        print(json.dumps(default_suite(methods, n)))
    elif suite == "encounter-model":
        print(json.dumps(encounter_model_suite(methods, n)))
    else:
        sys.exit(f"unknown suite {suite!r} (default or encounter-model)")


if __name__ == "__main__":
    if len(sys.argv) not in (3, 4):
        sys.exit(__doc__)
    main(sys.argv[1].split(","), int(sys.argv[2]), sys.argv[3] if len(sys.argv) == 4 else "default")
