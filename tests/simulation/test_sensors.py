"""The intruder's sensors: ADS-B rate, latency, dropouts and error match their settings."""

from __future__ import annotations

import math

import numpy as np
import pytest

from muas.errors import MuasInputError
from muas.simulation.sensors import (
    AdsbSensor,
    WhiteSensor,
    adsb_reports,
    gauss_markov,
    intruder_reports,
    sensor_from_name,
)

DT = 0.1


def _straight(duration_s: float) -> tuple[np.ndarray, np.ndarray]:
    t = np.arange(round(duration_s / DT) + 1) * DT
    intruder = np.array([0.0, 0.0, 300.0]) + t[:, None] * np.array([50.0, -20.0, 1.0])
    return t, intruder


LONG_T, LONG_INTRUDER = _straight(20_000.0)


def test_adsb_rate_latency_and_dropout_share_over_a_long_run() -> None:
    sensor = AdsbSensor()
    reports = adsb_reports(sensor, LONG_T, LONG_INTRUDER, np.random.default_rng(1))
    due = int(reports.due.sum())
    # One report per second of validity time.
    assert abs(due - 20_000.0 / sensor.report_period_s) <= 3
    # Latency: drawn in [0.5, 1.5] s; each report arrives at the next control step.
    assert sensor.latency_min_s <= reports.latency_s <= sensor.latency_max_s
    ages = reports.age_s[reports.delivered]
    assert ages.min() >= reports.latency_s - 1e-9
    assert ages.max() < reports.latency_s + DT + 1e-9
    # Dropouts: the long-run share matches the stated one (5 % single + 0.5 % bursts of 3-10).
    share = 1.0 - reports.delivered.sum() / due
    assert sensor.expected_dropout_share == pytest.approx(0.0799, abs=1e-3)
    assert share == pytest.approx(sensor.expected_dropout_share, abs=0.012)
    # Nothing arrives between reports.
    assert np.all(np.isnan(reports.position[~reports.delivered]))


def test_bursts_and_single_dropouts_separately() -> None:
    singles = AdsbSensor(burst_probability=0.0, dropout_probability=0.2)
    reports = adsb_reports(singles, LONG_T, LONG_INTRUDER, np.random.default_rng(2))
    share = 1.0 - reports.delivered.sum() / reports.due.sum()
    assert share == pytest.approx(0.2, abs=0.01)
    bursts = AdsbSensor(burst_probability=0.02, dropout_probability=0.0)
    reports = adsb_reports(bursts, LONG_T, LONG_INTRUDER, np.random.default_rng(3))
    lost = ~reports.delivered[reports.due]
    runs = np.diff(np.flatnonzero(np.diff(np.concatenate([[0], lost.astype(int), [0]]))))[::2]
    # Bursts of 3-10 reports (two bursts may touch: then longer), mean near 6.5.
    assert runs.min() >= bursts.burst_min_reports
    assert np.median(runs) == pytest.approx(6.5, abs=1.5)
    assert 1.0 - reports.delivered.sum() / reports.due.sum() == pytest.approx(
        bursts.expected_dropout_share, abs=0.015
    )


def test_a_fixed_latency_is_the_age_of_every_report() -> None:
    sensor = AdsbSensor(latency_min_s=0.7, latency_max_s=0.7)
    t, intruder = _straight(120.0)
    reports = adsb_reports(sensor, t, intruder, np.random.default_rng(4))
    ages = reports.age_s[reports.delivered]
    assert reports.latency_s == pytest.approx(0.7)
    assert np.all((ages >= 0.7 - 1e-9) & (ages < 0.8 + 1e-9))


def test_the_correlated_error_has_the_stated_sigma_and_time_constant() -> None:
    tau = 60.0
    sequence = gauss_markov(400_000, 1.0, (37.8, 37.8, 23.0), tau, np.random.default_rng(5))
    np.testing.assert_allclose(sequence.std(axis=0), [37.8, 37.8, 23.0], rtol=0.05)
    lag = round(tau)
    centred = sequence - sequence.mean(axis=0)
    rho = (centred[lag:] * centred[:-lag]).mean(axis=0) / centred.var(axis=0)
    np.testing.assert_allclose(rho, math.exp(-1.0), atol=0.05)
    # Slowly varying: neighbouring reports are almost the same error.
    rho_1 = (centred[1:] * centred[:-1]).mean(axis=0) / centred.var(axis=0)
    assert np.all(rho_1 > 0.97)


def test_the_reported_error_is_the_nacp_category_s() -> None:
    sensor = AdsbSensor(dropout_probability=0.0, burst_probability=0.0)
    assert sensor.horizontal_sigma_m == pytest.approx(92.6 / 2.4477, rel=1e-3)
    assert sensor.vertical_sigma_m == pytest.approx(45.0 / 1.96, rel=1e-3)
    reports = adsb_reports(sensor, LONG_T, LONG_INTRUDER, np.random.default_rng(6))
    at = np.flatnonzero(reports.delivered)
    valid = LONG_T[at] - reports.age_s[at]
    truth = np.column_stack([np.interp(valid, LONG_T, LONG_INTRUDER[:, i]) for i in range(3)])
    error = reports.position[at] - truth
    np.testing.assert_allclose(error.std(axis=0), sensor.sigmas_m, rtol=0.12)
    # About 95 % of the horizontal errors lie inside the category's EPU.
    inside = np.mean(np.hypot(error[:, 0], error[:, 1]) < 92.6)
    assert inside == pytest.approx(0.95, abs=0.03)


def test_same_generator_same_reports_and_white_is_the_run_s_noise() -> None:
    t, intruder = _straight(60.0)
    a = adsb_reports(AdsbSensor(), t, intruder, np.random.default_rng(7))
    b = adsb_reports(AdsbSensor(), t, intruder, np.random.default_rng(7))
    np.testing.assert_array_equal(a.position, b.position)
    np.testing.assert_array_equal(a.delivered, b.delivered)
    noise = np.random.default_rng(8).normal(0.0, 2.0, intruder.shape)
    white = intruder_reports(WhiteSensor(), t, intruder, noise, np.random.default_rng(9))
    np.testing.assert_array_equal(white.position, intruder + noise)
    assert white.delivered.all()
    assert not white.age_s.any()


def test_sensor_names_and_settings_are_checked() -> None:
    assert isinstance(sensor_from_name("adsb"), AdsbSensor)
    assert isinstance(sensor_from_name("white"), WhiteSensor)
    with pytest.raises(
        MuasInputError, match=r"unknown --sensor 'radar' \(choose from white, adsb\)"
    ):
        sensor_from_name("radar")
    with pytest.raises(MuasInputError, match="NACp"):
        AdsbSensor(nacp=4)
    with pytest.raises(MuasInputError, match="latency"):
        AdsbSensor(latency_min_s=2.0, latency_max_s=1.0)
    with pytest.raises(MuasInputError, match="dropout_probability"):
        AdsbSensor(dropout_probability=1.0)
