"""Campaign throughput on a real Ray cluster started on this machine: 1 and 2 worker nodes.

    python benchmarks/ray_cluster.py [RUNS]

Starts a head (``ray start --head``, no CPUs) and worker nodes of one CPU each
joined by address (``muas.simulation.cluster.LocalRayCluster``), flies the same
small encounter-model campaign (``none`` and ``risk-mpc``, σ = 2 m) with 1 and
then 2 worker nodes, and prints runs per second for each (one JSON object). The
first task on each node pays for importing muas there; the campaign's own wall
time is measured from submission to the last row.
"""

from __future__ import annotations

import json
import sys
import tempfile
import time
from pathlib import Path

from muas.simulation import CampaignSettings, run_campaign
from muas.simulation.cluster import LocalRayCluster
from muas.simulation.suites import TrafficSuiteSettings


def main(encounters: int) -> dict[str, float]:
    settings = CampaignSettings(
        encounters=encounters,
        noise_levels=(2.0,),
        methods=("none", "risk-mpc"),
        suite=TrafficSuiteSettings(),
        risk_ratios=True,
    )
    result: dict[str, float] = {"runs": 2.0 * encounters}
    with LocalRayCluster() as cluster, tempfile.TemporaryDirectory() as folder:
        for nodes in (1, 2):
            while len(cluster.nodes) < nodes:
                cluster.add_node(cpus=1)
            # Warm the new node's workers (import muas) on a throwaway campaign.
            run_campaign(
                CampaignSettings(
                    encounters=2,
                    noise_levels=(2.0,),
                    methods=("none",),
                    suite=TrafficSuiteSettings(),
                ),
                Path(folder) / f"warm-{nodes}",
                executor="ray",
                address=cluster.address,
            )
            started = time.perf_counter()
            run_campaign(
                settings, Path(folder) / f"c{nodes}", executor="ray", address=cluster.address
            )
            wall = time.perf_counter() - started
            result[f"nodes_{nodes}_wall_s"] = wall
            result[f"nodes_{nodes}_runs_per_s"] = 2.0 * encounters / wall
    return result


if __name__ == "__main__":
    print(json.dumps(main(int(sys.argv[1]) if len(sys.argv) > 1 else 20)))
