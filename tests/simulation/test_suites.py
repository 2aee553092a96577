"""Encounter-model and nuisance suites: reproducible, in range, placed as DAA validation does."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from muas.data.units import FOOT_M
from muas.errors import MuasInputError
from muas.simulation.metrics import closest_approach
from muas.simulation.suites import (
    TrafficSampler,
    TrafficSuiteSettings,
    check_suite_name,
    traffic_suite,
)


@pytest.fixture(scope="module")
def drawn() -> dict[str, list]:  # type: ignore[type-arg]
    return {
        name: [TrafficSampler(traffic_suite(name)).draw(i, 4) for i in range(12)]
        for name in ("encounter-model", "nuisance")
    }


def test_an_encounter_is_a_pure_function_of_settings_index_and_seed() -> None:
    settings = traffic_suite("encounter-model")
    a = TrafficSampler(settings).draw(3, 7)
    b = TrafficSampler(settings).draw(3, 7)  # another sampler: another process, same draw
    np.testing.assert_array_equal(a.intruder_positions, b.intruder_positions)
    np.testing.assert_array_equal(a.own_velocity, b.own_velocity)
    assert a.geometry == b.geometry
    other = TrafficSampler(settings).draw(4, 7)
    assert not np.array_equal(other.own_velocity, a.own_velocity)
    reseeded = TrafficSampler(settings).draw(3, 8)
    assert not np.array_equal(reseeded.own_velocity, a.own_velocity)


@pytest.mark.parametrize(
    ("name", "low_ft", "high_ft"), [("encounter-model", 0.0, 2000.0), ("nuisance", 500.0, 3000.0)]
)
def test_unmitigated_closest_approach_is_the_drawn_one(
    drawn: dict[str, list],  # type: ignore[type-arg]
    name: str,
    low_ft: float,
    high_ft: float,
) -> None:
    for e in drawn[name]:
        g = e.geometry
        assert low_ft * FOOT_M <= g["miss_m"] <= high_ft * FOOT_M
        assert abs(g["vertical_offset_m"]) <= 250.0 * FOOT_M
        assert 50.0 * FOOT_M <= e.own_position[2] <= 400.0 * FOOT_M
        assert 18.0 <= np.linalg.norm(e.own_velocity) <= 30.0
        assert e.own_velocity[2] == 0.0
        assert e.kind == "fwse-1200exclude"
        assert g["altitude_layer"] == 1.0
        assert e.intruder_positions[:, 2].min() >= 0.0  # never below the ground
        # Flown here, independently of the sampler: UAV on its nominal path.
        t = np.arange(e.steps + 1) * e.dt_s
        relative = e.intruder_positions - e.nominal.states(t)[:, :3]
        found = closest_approach(t, relative)
        assert found.horizontal_m == pytest.approx(g["miss_m"], abs=max(15.0, 0.05 * g["miss_m"]))
        assert found.time_horizontal_s == pytest.approx(g["t_cpa_s"], abs=3.0)
        at_cpa = round(g["t_cpa_s"] / e.dt_s)
        assert relative[at_cpa, 2] == pytest.approx(g["vertical_offset_m"], abs=1e-6)
        assert np.hypot(*relative[at_cpa, :2]) == pytest.approx(g["miss_m"], abs=1e-6)
        assert g["t_cpa_s"] >= 10.0 + 30.0 - 0.05  # after the warm-up and the approach
        warm = round(10.0 / e.dt_s)
        assert np.hypot(*relative[warm, :2]) >= 4000.0 * FOOT_M  # starts well clear


def test_the_nuisance_suite_never_draws_a_miss_below_500_ft(drawn: dict[str, list]) -> None:  # type: ignore[type-arg]
    misses = np.array([e.geometry["unmitigated_miss_h_m"] for e in drawn["nuisance"]])
    assert misses.min() >= 0.95 * 500.0 * FOOT_M
    assert drawn["nuisance"][0].geometry["miss_m"] != drawn["encounter-model"][0].geometry["miss_m"]


def test_suite_names_and_models_are_checked(tmp_path: Path) -> None:
    with pytest.raises(MuasInputError, match="unknown suite 'bogus'"):
        check_suite_name("bogus")
    bad = tmp_path / "model.txt"
    bad.write_text("# labels_initial\nnot a model\n")
    with pytest.raises(MuasInputError, match=r"model\.txt"):
        traffic_suite("encounter-model", str(bad))
    with pytest.raises(MuasInputError, match="unknown encounter model"):
        traffic_suite("nuisance", "no-such-model")
    with pytest.raises(MuasInputError, match="increasing"):
        TrafficSuiteSettings(horizontal_miss_ft=(2000.0, 0.0))


def test_another_model_by_name_gives_its_own_traffic() -> None:
    rotor = TrafficSampler(traffic_suite("encounter-model", "rotorcraft")).draw(0, 0)
    assert rotor.kind == "rotorcraft"
    assert (
        traffic_suite("encounter-model").model_sha256
        != traffic_suite("encounter-model", "rotorcraft").model_sha256
    )
