"""The benchmark harness: what it calls and what it reports."""

from __future__ import annotations

from muas.benchmarking.cases import all_cases
from muas.benchmarking.harness import BenchCase, select_cases, time_case


def test_warmup_then_repeats_and_ordered_statistics() -> None:
    calls: list[int] = []

    def setup(quick: bool):
        return (lambda: calls.append(1)), {"size": 3 if quick else 30}

    case = BenchCase("demo.count", setup, repeats=7, quick_repeats=2, warmup=3)
    result = time_case(case)
    assert len(calls) == 3 + 7
    assert result.n == 7
    assert result.min_s <= result.median_s <= result.p95_s <= result.max_s
    record = result.to_dict()
    assert record["name"] == "demo.count"
    assert record["size"] == 30
    assert time_case(case, quick=True).n == 2


def test_names_are_dotted_stage_first_and_unique() -> None:
    names = [c.name for c in all_cases()]
    assert len(names) == len(set(names))
    # The stages, and the airspace simulation's own (its cases are named as the issue asks).
    stages = {"data", "prediction", "risk", "control", "simulation", "airspace"}
    assert all(name.split(".")[0] in stages for name in names)
    assert [c.name for c in select_cases(all_cases(), ["data.adsb"])] == ["data.adsb.import"]
