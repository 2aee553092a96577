"""The closed loop: metrics, the monitor's decisions, determinism, scenario files."""

from __future__ import annotations

import dataclasses
from pathlib import Path

import numpy as np
import pytest

from muas.control import DEFAULT, make_controller
from muas.errors import MuasInputError
from muas.prediction.priors import physical_predictor
from muas.safety import SafetyMonitor, StraightPath, WaypointRoute
from muas.safety.tracking import turn_extrapolation
from muas.simulation import (
    Encounter,
    EncounterSampler,
    SuiteSettings,
    load_scenario,
    parse_method,
    run_metrics,
    simulate,
)

CTR = physical_predictor("ctr")


def head_on(miss_m: float = 2.0, duration_s: float = 40.0, vertical_m: float = 0.0) -> Encounter:
    steps = round(duration_s / 0.1)
    t = np.arange(steps + 1) * 0.1
    start = np.array([1500.0, miss_m, 300.0 + vertical_m])
    intruder = start + t[:, None] * np.array([-50.0, 0.0, 0.0])
    return Encounter(
        "head-on", np.array([0.0, 0.0, 300.0]), np.array([20.0, 0.0, 0.0]), intruder, 0.1
    )


def test_metrics_of_a_hand_made_run() -> None:
    t = np.array([0.0, 1.0, 2.0, 3.0])
    own = np.array([[0, 0, 0], [10, 0, 0], [20, 5, 0], [30, 0, 0]], dtype=float)
    nominal = np.array([[0, 0, 0], [10, 0, 0], [20, 0, 0], [30, 0, 0]], dtype=float)
    intruder = np.array([[60, 0, 4], [45, 3, 4], [26, 13, 4], [0, 0, 4]], dtype=float)
    metrics = run_metrics(
        t,
        own,
        intruder,
        nominal,
        np.array([0.1, 0.3]),
        np.array([0, 1, 1, 0]),
        np.array([np.nan, 0.002, 0.004, np.nan]),
        2,
        collision_distance_m=10.0,
    )
    assert metrics["min_distance_m"] == pytest.approx(10.0)  # (6, 8) horizontal at t = 2
    assert metrics["min_distance_3d_m"] == pytest.approx(np.sqrt(116.0))
    assert metrics["success"] is True
    assert metrics["mean_collision_prob"] == pytest.approx(0.2)
    assert metrics["alert_time_s"] == 1.0
    assert metrics["max_deviation_m"] == pytest.approx(5.0)
    assert metrics["extra_distance_m"] == pytest.approx(2 * np.hypot(10, 5) - 20)
    assert metrics["mean_solve_ms"] == pytest.approx(3.0)
    assert metrics["fallbacks"] == 2
    failed = run_metrics(
        t,
        own,
        intruder + np.array([0.0, -3.0, -4.0]),
        nominal,
        np.array([]),
        np.zeros(4),
        np.full(4, np.nan),
        0,
        10.0,
    )
    assert failed["success"] is False
    assert failed["alert_time_s"] is None
    assert failed["mean_collision_prob"] is None


def test_vo_mpc_resolves_a_head_on_at_zero_noise_and_no_avoidance_does_not() -> None:
    encounter = head_on()
    resolved = simulate(encounter, parse_method("vo-mpc"), CTR, 0.0, 0)
    assert resolved.metrics["success"]
    # The paper's 75 m activation resolves it narrowly; the VO from the alert on, widely.
    early = simulate(encounter, parse_method("vo-mpc-alert"), CTR, 0.0, 0)
    assert early.metrics["min_distance_3d_m"] >= 20.0
    assert early.metrics["min_distance_3d_m"] > resolved.metrics["min_distance_3d_m"] + 5
    assert resolved.metrics["alert_time_s"] is not None
    assert "avoid" in resolved.mode
    assert resolved.mode[-1] == "nominal"
    assert resolved.metrics["final_deviation_m"] < 10.0
    unresolved = simulate(encounter, parse_method("none"), CTR, 0.0, 0)
    assert not unresolved.metrics["success"]
    assert unresolved.metrics["min_distance_3d_m"] < 3.0
    # SPEC §9 events of the same runs: the unmitigated 2 m miss is a collision and an NMAC.
    assert unresolved.metrics["collision"]
    assert unresolved.metrics["nmac"]
    assert unresolved.metrics["lowc_suas"]
    assert unresolved.metrics["min_separation_3d_m"] <= unresolved.metrics["min_distance_3d_m"]
    assert unresolved.metrics["max_slack_m"] == 0.0  # no controller, no slack
    # The slack the solver accepted is recorded per step, and summarised.
    slack = resolved.distance_violation_m
    assert slack is not None
    assert slack.shape == resolved.t.shape
    assert np.isnan(slack[np.array(resolved.mode) == "nominal"]).all()
    assert resolved.metrics["max_slack_m"] == pytest.approx(float(np.nanmax(slack)))
    assert resolved.metrics["alert_lead_s"] == pytest.approx(
        encounter.unmitigated_cpa_s - resolved.metrics["alert_time_s"]
    )
    assert encounter.unmitigated_cpa_s == encounter.unmitigated_miss()[0]


def test_same_seed_same_run_and_methods_share_the_noise() -> None:
    encounter = head_on()
    a = simulate(encounter, parse_method("mpc"), CTR, 1.0, 3)
    b = simulate(encounter, parse_method("mpc"), CTR, 1.0, 3)
    np.testing.assert_array_equal(a.own, b.own)
    np.testing.assert_array_equal(a.p_step, b.p_step)
    c = simulate(encounter, parse_method("mpc"), CTR, 1.0, 4)
    assert not np.array_equal(a.own, c.own)


def test_the_monitor_runs_without_the_simulator() -> None:
    # A flight stack's view: measurements in, decisions out.
    model = DEFAULT
    path = StraightPath(np.array([0.0, 0.0, 300.0]), np.array([20.0, 0.0, 0.0]))
    monitor = SafetyMonitor(model, path, CTR, make_controller("vo-mpc", "osqp", model))
    encounter = head_on()
    rng = np.random.default_rng(0)
    own = np.array([0.0, 0.0, 300.0, 20.0, 0.0, 0.0])
    decisions = []
    for i in range(250):
        decision = monitor.step(
            i * 0.1,
            own[:3] + rng.normal(0, 1, 3),
            encounter.intruder_positions[i] + rng.normal(0, 1, 3),
        )
        decisions.append(decision)
        own = np.concatenate(
            [own[:3] + own[3:] * 0.1 + 0.005 * decision.accel, own[3:] + 0.1 * decision.accel]
        )
    assert np.isnan(decisions[0].p_step)
    assert not decisions[0].assessed
    first = next(d for d in decisions if d.assessed)
    assert first.t == pytest.approx(9.0)  # ten 1 s samples of history
    assert any(d.alert for d in decisions)
    avoiding = [d for d in decisions if d.mode == "avoid"]
    assert avoiding
    assert all(d.control is not None for d in avoiding)
    for d in decisions:
        assert np.hypot(*d.accel[:2]) <= model.max_accel_horizontal_mps2 + 1e-6


def test_turn_extrapolation_follows_a_steady_turn() -> None:
    omega = np.radians(10.0)
    v = np.array([50.0, 0.0, 1.0])
    a = np.array([0.0, 50.0 * omega, 0.0])  # centripetal, turning left
    future = turn_extrapolation(np.concatenate([np.zeros(3), v, a]), np.array([0.0, 2.0]))
    expected = np.array([50 * np.sin(2 * omega) / omega, 50 * (1 - np.cos(2 * omega)) / omega, 2.0])
    np.testing.assert_allclose(future[1], expected, atol=1e-9)


def test_waypoint_route_flies_its_legs() -> None:
    route = WaypointRoute(np.array([[0, 0, 100], [100, 0, 100], [100, 100, 100]], float), 10.0)
    states = route.states(np.array([0.0, 5.0, 15.0, 30.0]))
    np.testing.assert_allclose(states[1, :3], [50, 0, 100])
    np.testing.assert_allclose(states[2, :3], [100, 50, 100])
    np.testing.assert_allclose(states[3, 3:], [0, 10, 0])
    with pytest.raises(MuasInputError, match="two waypoints"):
        WaypointRoute(np.array([[0, 0, 0]], float), 10.0)


def test_encounter_suite_is_reproducible_and_near_collision(small_dataset) -> None:  # type: ignore[no-untyped-def]
    sampler = EncounterSampler(dataset=small_dataset)
    a = [sampler.draw(i, 11) for i in range(12)]
    b = [EncounterSampler(dataset=small_dataset).draw(i, 11) for i in range(12)]
    for x, y in zip(a, b, strict=True):
        np.testing.assert_array_equal(x.intruder_positions, y.intruder_positions)
    kinds = {e.kind for e in a}
    assert "turn" in kinds
    assert kinds - {"turn"}
    for e in a:
        t_cpa, miss = e.unmitigated_miss()
        assert miss < 15.0  # a near collision if nobody avoids
        assert e.geometry["closing_mps"] >= SuiteSettings().min_closing_mps
        assert t_cpa > SuiteSettings().warmup_s


def _write(path: Path, text: str) -> Path:
    path.write_text(text, encoding="utf-8")
    return path


GOOD = """
[own]
position = [0.0, 0.0, 300.0]
velocity = [20.0, 0.0, 0.0]
preset = "default"

[intruder]
position = [1500.0, 5.0, 300.0]
velocity = [-50.0, 0.0, 0.0]
turn_rate_dps = 1.0

[sim]
duration_s = 30.0
noise_sigma_m = 2.0
seed = 4
"""


def test_scenario_file_is_read(tmp_path: Path) -> None:
    scenario = load_scenario(_write(tmp_path / "s.toml", GOOD))
    assert scenario.noise_sigma_m == 2.0
    assert scenario.seed == 4
    assert scenario.encounter.steps == 300
    assert scenario.encounter.kind == "turn"
    np.testing.assert_allclose(scenario.encounter.intruder_positions[0], [1500, 5, 300])


@pytest.mark.parametrize(
    ("change", "message"),
    [
        (("turn_rate_dps = 1.0", "turn_rate_dps = 1.0\nbank = 3"), "unknown key.*bank.*intruder"),
        (("[sim]", "[wind]\nspeed = 3\n[sim]"), r"unknown section \[wind\]"),
        (("velocity = [20.0, 0.0, 0.0]", "velocity = [60.0, 0.0, 0.0]"), "outside the UAV's 5–35"),
        (("velocity = [20.0, 0.0, 0.0]", "velocity = [-2.0, 0.0, 0.0]"), "outside the UAV's 5–35"),
        (("velocity = [-50.0, 0.0, 0.0]", "velocity = [-400.0, 0.0, 0.0]"), "beyond a manned"),
        (("duration_s = 30.0", "duration_s = -1.0"), "duration_s"),
        (("noise_sigma_m = 2.0", "noise_sigma_m = -2.0"), "noise_sigma_m"),
        (("position = [1500.0, 5.0, 300.0]", "position = [1500.0, 5.0]"), "three numbers"),
        (('preset = "default"', 'preset = "jet"'), "preset"),
    ],
)
def test_bad_scenario_files_are_refused(
    tmp_path: Path, change: tuple[str, str], message: str
) -> None:
    text = GOOD.replace(*change, 1)
    with pytest.raises(MuasInputError, match=message):
        load_scenario(_write(tmp_path / "bad.toml", text))


def test_risk_mpc_can_assess_the_separation_its_plan_keeps() -> None:
    # A head-on pass 100 m abeam: outside the paper's D_s = 40 m, inside the NMAC volume
    # and the 160 m the plan keeps. Asked about 160 m, the risk sees the conflict.
    from muas.simulation.wiring import SimulationSettings

    encounter = head_on(miss_m=100.0)
    method = parse_method("risk-mpc")
    predictor = physical_predictor("ctr", "per-window")
    default = simulate(encounter, method, predictor, 1.0, 0, SimulationSettings()).metrics
    planned = SimulationSettings(risk_mpc_separation_m=160.0)
    wide = simulate(encounter, method, predictor, 1.0, 0, planned).metrics
    assert wide["max_collision_prob"] > default["max_collision_prob"] + 0.3
    assert np.isfinite(wide["alert_time_s"])
    assert wide["min_separation_h_m"] > default["min_separation_h_m"]


def test_risk_mpc_asked_about_the_nmac_volume_sees_a_pass_abeam_not_one_above() -> None:
    # The NMAC volume (152.4 m across, ±30.48 m high) with each forecast's own horizontal
    # and vertical spreads: a head-on pass 100 m abeam at the same height alerts and is
    # avoided; the same pass 60 m above the UAV raises nothing, where the sphere of
    # radius 152.4 m sees a conflict.
    from muas.simulation.wiring import SimulationSettings

    method = parse_method("risk-mpc:blend")
    predictor = physical_predictor("blend", "per-window-hv")
    nmac = SimulationSettings(risk_mpc_separation_m=152.4, risk_mpc_vertical_separation_m=30.48)
    sphere = SimulationSettings(risk_mpc_separation_m=152.4)
    abeam = simulate(head_on(miss_m=100.0), method, predictor, 1.0, 0, nmac).metrics
    assert np.isfinite(abeam["alert_time_s"])
    assert abeam["min_separation_h_m"] > 152.4
    above = head_on(miss_m=100.0, vertical_m=60.0)
    quiet = simulate(above, method, predictor, 1.0, 0, nmac).metrics
    assert quiet["alert_time_s"] is None
    assert quiet["max_deviation_m"] < 5.0
    loud = simulate(above, method, predictor, 1.0, 0, sphere).metrics
    assert np.isfinite(loud["alert_time_s"])


def test_a_risk_mpc_run_scores_its_assessments_over_its_own_look_ahead() -> None:
    # Each assessment's P_total is scored over the look-ahead it was computed for:
    # risk-mpc's own k where it has one (6 here), not the monitor's 10.
    from muas.simulation.metrics import window_minimum_m
    from muas.simulation.wiring import SimulationSettings

    method = parse_method("risk-mpc:blend")
    predictor = physical_predictor("blend", "per-window-hv")
    short = SimulationSettings(
        risk_mpc_separation_m=152.4, risk_mpc_vertical_separation_m=30.48, risk_mpc_joint_steps=6
    )
    assert short.monitor.tdc.joint_steps == 10
    record = simulate(head_on(miss_m=100.0), method, predictor, 1.0, 0, short)
    starts = np.asarray(record.metrics["assessment_t_s"])
    relative = record.intruder - record.own[:, :3]
    scored = np.asarray(record.metrics["assessment_min_separation_m"])
    np.testing.assert_allclose(scored, window_minimum_m(record.t, relative, starts, 6.0))
    assert np.any(scored > window_minimum_m(record.t, relative, starts, 10.0) + 1.0)
    # The cones' whole reach: k - 1 + Tc steps (Tc = 10).
    reach = np.asarray(record.metrics["assessment_min_separation_reach_m"])
    steps = 6 - 1 + short.monitor.tdc.cone_steps
    np.testing.assert_allclose(reach, window_minimum_m(record.t, relative, starts, steps * 1.0))


def test_nmac_alerting_changes_risk_mpc_only() -> None:
    from muas.simulation.wiring import build_monitor, nmac_alerting

    settings = nmac_alerting()
    assert settings.prior_spread == "per-window-hv"
    path = StraightPath(np.zeros(3), np.array([20.0, 0.0, 0.0]))
    predictor = physical_predictor("blend", settings.prior_spread)
    rng = np.random.default_rng(0)
    risk = build_monitor(parse_method("risk-mpc"), predictor, DEFAULT, path, 1.0, rng, settings)
    paper = build_monitor(parse_method("mpc"), predictor, DEFAULT, path, 1.0, rng, settings)
    tdc = risk.settings.tdc
    assert (tdc.separation_m, tdc.vertical_separation_m, tdc.joint_steps) == (152.4, 30.48, 6)
    assert (paper.settings.tdc.separation_m, paper.settings.tdc.vertical_separation_m) == (
        40.0,
        None,
    )
    assert paper.settings.tdc.joint_steps == 10
    assert tdc.vertical_volume == "ellipsoid"  # as measured; the cylinder is asked for
    cylinder = dataclasses.replace(settings, risk_mpc_vertical_volume="cylinder")
    risk = build_monitor(parse_method("risk-mpc"), predictor, DEFAULT, path, 1.0, rng, cylinder)
    paper = build_monitor(parse_method("mpc"), predictor, DEFAULT, path, 1.0, rng, cylinder)
    assert risk.settings.tdc.cylinder
    assert not paper.settings.tdc.cylinder
    with pytest.raises(MuasInputError, match="cylindrical conflict volume needs a vertical"):
        dataclasses.replace(
            settings, risk_mpc_vertical_separation_m=None, risk_mpc_vertical_volume="cylinder"
        )


def test_vertical_passes_change_risk_mpc_only_and_hold_it_while_beside() -> None:
    from muas.simulation.campaign import CampaignSettings
    from muas.simulation.wiring import VERTICAL_PASS_M, build_monitor, vertical_passes

    settings = vertical_passes(rule="fallback")
    assert settings.risk_mpc.vertical_pass_m == VERTICAL_PASS_M == 40.0
    assert settings.risk_mpc.vertical_rule == "fallback"
    path = StraightPath(np.zeros(3), np.array([20.0, 0.0, 0.0]))
    predictor = physical_predictor("ctr")
    rng = np.random.default_rng(0)
    risk = build_monitor(parse_method("risk-mpc"), predictor, DEFAULT, path, 1.0, rng, settings)
    paper = build_monitor(parse_method("vo-mpc"), predictor, DEFAULT, path, 1.0, rng, settings)
    assert risk.settings.release_horizontal_m == settings.risk_mpc.plan_separation_m == 160.0
    assert paper.settings.release_horizontal_m == 0.0
    # Off, none of it is in a campaign's fingerprint (earlier folders resume); on, it is.
    plain = CampaignSettings().fingerprint()["simulation"]
    assert "vertical_pass_m" not in plain["risk_mpc"]
    assert "release_horizontal_m" not in plain["monitor"]
    on = CampaignSettings(simulation=settings).fingerprint()["simulation"]["risk_mpc"]
    assert (on["vertical_pass_m"], on["vertical_rule"]) == (40.0, "fallback")


def test_only_risk_mpc_takes_the_near_term_and_the_immediate_alert() -> None:
    # The paper's methods keep the predictor's forecast and the plain threshold, so that
    # Table 3 stays the paper's reading; risk-mpc's monitor gets both of its settings.
    from muas.safety import FilteredAlert, ThresholdAlert
    from muas.simulation.wiring import RISK_MPC_IMMEDIATE, SimulationSettings, build_monitor

    path = StraightPath(np.zeros(3), np.array([20.0, 0.0, 0.0]))
    predictor = physical_predictor("ctr")
    rng = np.random.default_rng(0)
    monitors = {
        name: build_monitor(parse_method(name), predictor, DEFAULT, path, 1.0, rng)
        for name in ("risk-mpc", "vo-mpc-alert", "mpc")
    }
    risk = monitors.pop("risk-mpc")
    assert risk.settings.near_term_s == SimulationSettings().risk_mpc_near_term_s == 5.0
    assert isinstance(risk.alerting, FilteredAlert)
    assert risk.alerting.settings.immediate_threshold == RISK_MPC_IMMEDIATE == 0.5
    for monitor in monitors.values():
        assert monitor.settings.near_term_s == 0.0
        assert isinstance(monitor.alerting, ThresholdAlert)


def weave(
    amplitude_rad: float = 0.6, period_s: float = 12.0, duration_s: float = 45.0
) -> Encounter:
    """An intruder weaving at 50 m/s (heading π + A·sin(2πt/T)) whose mean track runs
    head-on through the UAV's path."""
    steps = round(duration_s / 0.1)
    t = np.arange(steps + 1) * 0.1
    heading = np.pi + amplitude_rad * np.sin(2 * np.pi * t / period_s)
    velocity = 50.0 * np.column_stack([np.cos(heading), np.sin(heading)])
    xy = np.array([1800.0, 0.0]) + np.vstack([[0.0, 0.0], np.cumsum(velocity[:-1] * 0.1, axis=0)])
    xy[:, 1] -= xy[:, 1].mean()
    intruder = np.column_stack([xy, np.full(len(t), 300.0)])
    return Encounter(
        "weave", np.array([0.0, 0.0, 300.0]), np.array([20.0, 0.0, 0.0]), intruder, 0.1
    )


def test_blend_alerts_earlier_than_ctr_on_a_weaving_intruder() -> None:
    # CTR carries the turn of a weave that has already reversed: its forecast turns away
    # from the UAV and the alert comes late; the blend leans to CV's average heading.
    from muas.simulation.wiring import SimulationSettings

    # The predictor's own effect on the miss is measured without the plan's forecast
    # memory (which holds a plan whose forecast swings away, ctr's here).
    encounter = weave()
    assert simulate(encounter, parse_method("none"), CTR, 2.0, 0).metrics["min_distance_3d_m"] < 10
    settings = SimulationSettings()
    latest_only = dataclasses.replace(
        settings, risk_mpc=dataclasses.replace(settings.risk_mpc, forecast_memory_s=0.0)
    )
    lead, closest, remembering = {}, {}, {}
    for name in ("ctr", "blend"):
        method, predictor = parse_method(f"risk-mpc:{name}"), physical_predictor(name)
        run = simulate(encounter, method, predictor, 2.0, 0, latest_only)
        lead[name] = encounter.unmitigated_cpa_s - run.metrics["alert_time_s"]
        closest[name] = run.metrics["min_distance_3d_m"]
        remembering[name] = simulate(encounter, method, predictor, 2.0, 0).metrics
    assert lead["blend"] >= lead["ctr"] + 4.0  # measured 13.4 s against 7.4 s
    assert closest["blend"] >= closest["ctr"] + 30.0  # 117 m against 33 m
    # With the memory (the default) the alerts are the same and both pass about 50 m off
    # (ctr 50.5, blend 49.2 m: blend's tactical VO side flips once more than without it).
    for name in ("ctr", "blend"):
        assert encounter.unmitigated_cpa_s - remembering[name]["alert_time_s"] == lead[name]
        assert remembering[name]["min_distance_3d_m"] >= 40.0


def test_risk_mpc_looks_further_ahead_where_the_sensor_has_its_own_error() -> None:
    """With ``risk_mpc_surveillance_joint_steps`` the k of risk-mpc's alert changes where the
    monitor is told the sensor's error (ADS-B), and nowhere else."""
    from muas.simulation.wiring import SimulationSettings, risk_tdc_settings

    method = parse_method("risk-mpc")
    settings = SimulationSettings(risk_mpc_joint_steps=6, risk_mpc_surveillance_joint_steps=10)
    adsb = dataclasses.replace(
        settings, monitor=dataclasses.replace(settings.monitor, intruder_sigma_m=(37.8,) * 3)
    )
    assert risk_tdc_settings(method, settings).joint_steps == 6
    assert risk_tdc_settings(method, adsb).joint_steps == 10
    assert risk_tdc_settings(parse_method("vo-mpc"), adsb).joint_steps == 10  # the monitor's
    assert risk_tdc_settings(parse_method("vo-mpc"), adsb) == adsb.monitor.tdc
    with pytest.raises(MuasInputError, match="joint_steps must be an integer >= 1"):
        SimulationSettings(risk_mpc_surveillance_joint_steps=0)
    # NMAC alerting: 19 s ahead with ADS-B (the run's settings for that sensor), 15 s else.
    from muas.simulation.run import _robust_settings
    from muas.simulation.sensors import AdsbSensor, WhiteSensor
    from muas.simulation.wiring import nmac_alerting

    nmac = nmac_alerting()
    assert risk_tdc_settings(method, _robust_settings(nmac, AdsbSensor(), None)).joint_steps == 10
    assert risk_tdc_settings(method, _robust_settings(nmac, WhiteSensor(), None)).joint_steps == 6
