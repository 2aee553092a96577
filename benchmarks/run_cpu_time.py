"""CPU seconds per run of methods on the default suite (σ = 2 m, ``ctr`` in the loop).

    python benchmarks/run_cpu_time.py none,mpc,vo-mpc 8

Flies encounters 0..N−1 of the default suite per method (after one warm-up run)
and prints one JSON object: method -> mean CPU seconds per run. Run it on the
old and the new tree in turn, interleaved (old, new, old, new), and compare the
medians: the machine is noisy.
"""

from __future__ import annotations

import json
import sys
import time

import numpy as np

from muas.prediction.priors import physical_predictor
from muas.simulation import EncounterSampler, parse_method, simulate


def main(methods: list[str], n: int) -> None:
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
    print(json.dumps(result))


if __name__ == "__main__":
    if len(sys.argv) != 3:
        sys.exit(__doc__)
    main(sys.argv[1].split(","), int(sys.argv[2]))
