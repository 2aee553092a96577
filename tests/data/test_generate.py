"""JSBSim maneuver generation: physics, determinism, bad settings."""

from __future__ import annotations

import numpy as np
import pandas as pd
import pytest

from muas.data.generate import GenerationSettings, generate_dataset
from muas.errors import MuasInputError


@pytest.fixture(scope="module")
def dataset():
    return generate_dataset(GenerationSettings(per_class=2, seed=7, jobs=2))


def test_every_class_is_present_and_valid(dataset) -> None:
    table, report = dataset
    assert report.trajectories == 10
    assert report.given_up == 0
    assert sorted(table.frame.groupby("traj_id")["maneuver"].first().value_counts().items()) == [
        ("circling", 2),
        ("dive", 2),
        ("level", 2),
        ("roll", 2),
        ("s_turn", 2),
    ]
    assert set(table.frame["role"]) == {"manned"}
    assert set(table.frame["aircraft"]) == {"c172x"}
    for _, rows in table.groups():
        np.testing.assert_allclose(np.diff(rows["t"]), 0.1, atol=1e-9)
        assert rows["t"].iloc[-1] == pytest.approx(60.0)
        speed = np.linalg.norm(rows[["vx", "vy", "vz"]].to_numpy(), axis=1)
        assert speed.min() > 20  # a C172 in m/s, wind included
        assert speed.max() < 95
        # Velocities agree with the positions they come with.
        from_positions = np.gradient(rows[["x", "y", "z"]].to_numpy(), rows["t"].to_numpy(), axis=0)
        error = np.abs(from_positions - rows[["vx", "vy", "vz"]].to_numpy())
        assert np.median(error) < 0.5


def _heading_change_deg(rows: pd.DataFrame) -> float:
    heading = np.unwrap(np.arctan2(rows["vx"].to_numpy(), rows["vy"].to_numpy()))
    return float(np.degrees(abs(heading[-1] - heading[0])))


def test_classes_look_like_their_names(dataset) -> None:
    table, report = dataset
    for traj_id, rows in table.groups():
        maneuver = rows["maneuver"].iloc[0]
        altitude_change = float(np.ptp(rows["z"]))
        turned = _heading_change_deg(rows)
        if maneuver == "level":
            assert altitude_change < 80, traj_id
            assert turned < 25, traj_id
        elif maneuver == "circling":
            assert turned > 90, traj_id
        elif maneuver == "dive":
            assert rows["z"].iloc[0] - rows["z"].min() > 60, traj_id
            assert rows["vz"].min() < -8, traj_id
    assert report.per_class["circling"]["abs_heading_change_deg"] > 150
    assert report.per_class["roll"]["max_bank_deg"] > 40
    assert report.per_class["dive"]["max_load_factor"] > 1.5


def test_same_seed_same_data_whatever_the_jobs() -> None:
    settings = GenerationSettings(
        per_class=1, seed=3, duration_s=20.0, maneuvers=("s_turn", "dive")
    )
    one, _ = generate_dataset(GenerationSettings(**{**settings.__dict__, "jobs": 1}))
    two, _ = generate_dataset(GenerationSettings(**{**settings.__dict__, "jobs": 2}))
    pd.testing.assert_frame_equal(one.frame, two.frame)
    other, _ = generate_dataset(GenerationSettings(**{**settings.__dict__, "seed": 4}))
    assert not np.allclose(other.frame["x"].to_numpy()[:50], one.frame["x"].to_numpy()[:50])


@pytest.mark.parametrize(
    ("settings", "message"),
    [
        ({"per_class": 0}, "--per-class must be a positive integer"),
        ({"aircraft": ("pa28",)}, "unknown aircraft 'pa28'"),
        ({"maneuvers": ("loop",)}, "unknown maneuver loop"),
        ({"dt_s": 0.001}, "finer than the 30 Hz recording rate"),
        ({"jobs": -1}, "--jobs must be >= 0"),
    ],
)
def test_bad_settings(settings: dict, message: str) -> None:
    with pytest.raises(MuasInputError, match=message):
        GenerationSettings(**settings)


@pytest.mark.slow
def test_both_aircraft_fly_every_class() -> None:
    table, report = generate_dataset(
        GenerationSettings(per_class=10, seed=11, aircraft=("c172x", "t6texan2"))
    )
    assert report.trajectories == 50
    assert set(table.frame["aircraft"]) == {"c172x", "t6texan2"}
    assert report.given_up == 0


def test_the_report_shows_real_numbers_not_placeholders() -> None:
    from muas.data.generate.dataset import GenerationReport

    report = GenerationReport(trajectories=1, attempts=4)
    report.reject("dive: lost 120 m, at least 150 m needed")
    report.reject("airspeed 36 kt left the envelope at t=5.0 s")
    report.reject("airspeed 31 kt left the envelope at t=7.5 s")
    lines = report.lines()
    assert "rejected 1: dive: lost 120 m, at least 150 m needed" in lines
    assert "rejected 2, e.g. airspeed 36 kt left the envelope at t=5.0 s" in lines
    assert not any("#" in line for line in lines)
