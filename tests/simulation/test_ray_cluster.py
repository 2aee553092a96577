"""A real Ray cluster: a head started with ``ray start --head`` and worker nodes joined by
address, all on this machine. The campaign's rows match the local pool's, and a worker
node killed mid-campaign loses and duplicates no run."""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

import pandas as pd
import pytest

from muas.simulation import CampaignSettings, SimulationSettings, SuiteSettings, run_campaign
from muas.simulation.campaign import CHECKPOINT
from muas.simulation.wiring import with_tdc

pytest.importorskip("ray")
from muas.simulation.cluster import LocalRayCluster

TIMING = ["mean_solve_ms", "max_solve_ms"]  # wall time: not part of the result


def _settings() -> CampaignSettings:
    return CampaignSettings(
        encounters=4,
        noise_levels=(1.0,),
        methods=("none", "vo-mpc-alert"),
        seed=5,
        simulation=with_tdc(SimulationSettings(), trials=200),
        suite=SuiteSettings(time_to_cpa_s=(10.0, 12.0), after_cpa_s=4.0),
    )


def _rows(frame: pd.DataFrame) -> pd.DataFrame:
    return frame.drop(columns=TIMING).reset_index(drop=True)


@pytest.fixture(scope="module")
def cluster():  # type: ignore[no-untyped-def]
    with LocalRayCluster() as started:
        started.add_node(cpus=1)
        started.add_node(cpus=1)
        yield started


@pytest.fixture(scope="module")
def local(small_dataset, tmp_path_factory: pytest.TempPathFactory) -> pd.DataFrame:  # type: ignore[no-untyped-def]
    return run_campaign(_settings(), tmp_path_factory.mktemp("local") / "c", small_dataset, jobs=1)


def test_a_campaign_on_the_cluster_gives_the_local_pool_s_rows(  # type: ignore[no-untyped-def]
    cluster, local: pd.DataFrame, small_dataset, tmp_path: Path
) -> None:
    assert cluster.cpus() == 2
    on_cluster = run_campaign(
        _settings(), tmp_path / "c", small_dataset, executor="ray", address=cluster.address
    )
    pd.testing.assert_frame_equal(_rows(on_cluster), _rows(local))


def test_a_worker_node_killed_mid_campaign_loses_and_duplicates_nothing(  # type: ignore[no-untyped-def]
    cluster, local: pd.DataFrame, small_dataset, tmp_path: Path
) -> None:
    killed: list[int] = []

    def kill_after_two(done: int, _total: int) -> None:
        if done == 2 and not killed:
            killed.append(cluster.kill_node(cluster.nodes[0]))

    out = tmp_path / "c"
    runs = run_campaign(
        _settings(),
        out,
        small_dataset,
        executor="ray",
        address=cluster.address,
        progress=kill_after_two,
    )
    assert killed
    assert killed[0] >= 1
    cluster.wait_for_cpus(1)  # the head sees the node go (health checks; raises if not)
    assert runs["error"].isna().all()
    pd.testing.assert_frame_equal(_rows(runs), _rows(local))
    lines = [json.loads(line) for line in (out / CHECKPOINT).read_text().splitlines()]
    keys: list[Any] = [(r["encounter"], r["noise"], r["method"]) for r in lines]
    assert len(keys) == len(set(keys)) == len(local)  # each run exactly once
