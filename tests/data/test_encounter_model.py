"""The encounter-model sampler, checked against the model files themselves.

The exact marginals below are computed by this test's own reading of the file
and a dense product of the network's conditional tables (einsum), independent
of the sampler's parser and index arithmetic. Chi-square tests use a fixed
seed and require p > 1e-3.
"""

from __future__ import annotations

import math
import string
from pathlib import Path

import numpy as np
import pytest
from scipy.stats import chisquare

from muas.data.encounter_model import (
    RATE_ROLES,
    SHIPPED_MODELS,
    TO_SI,
    EncounterModelError,
    load_encounter_model,
    model_directory,
    read_encounter_model,
    sample_initial_states,
    sample_rates,
    sample_track,
    sample_tracks,
)
from muas.errors import MuasInputError

SAMPLES = 20_000
P_MIN = 1e-3


# --- an independent reading of the format ------------------------------------------------


def read_sections(path: Path) -> dict[str, list[str]]:
    sections: dict[str, list[str]] = {}
    current = ""
    for line in path.read_text().splitlines():
        if line.startswith("#"):
            current = line[1:].strip()
            sections[current] = []
        elif line.strip():
            sections[current].append(line.strip())
    return sections


def exact_initial_joint(path: Path) -> tuple[list[str], np.ndarray]:
    """The initial network's joint distribution as a dense array (one axis per variable)."""
    sections = read_sections(path)
    labels = [s.strip().strip('"') for s in sections["labels_initial"][0].split(",")]
    n = len(labels)
    bins = [int(x) for x in sections["r_initial"][0].split()]
    graph = np.array([[int(x) for x in row.split()] for row in sections["G_initial"]])
    counts = np.array(" ".join(sections["N_initial"]).split(), dtype=float)
    letters = string.ascii_letters[:n]
    operands: list[np.ndarray] = []
    subscripts: list[str] = []
    start = 0
    for i in range(n):
        parents = [p for p in range(n) if graph[p, i]]
        shape = [bins[i], *(bins[p] for p in parents)]
        size = int(np.prod(shape))
        table = counts[start : start + size].reshape(shape, order="F")
        start += size
        totals = table.sum(axis=0, keepdims=True)
        operands.append(np.divide(table, totals, out=np.zeros_like(table), where=totals > 0))
        subscripts.append(letters[i] + "".join(letters[p] for p in parents))
    assert start == counts.size
    joint = np.einsum(",".join(subscripts) + "->" + letters, *operands)
    return labels, joint


def exact_marginal(path: Path, label: str, layer: int | None = None) -> np.ndarray:
    labels, joint = exact_initial_joint(path)
    if layer is not None:
        axis = labels.index("L")
        joint = np.take(joint, [layer - 1], axis=axis)
    axis = labels.index(label)
    marginal = joint.sum(axis=tuple(a for a in range(joint.ndim) if a != axis))
    return marginal / marginal.sum()


def assert_matches(observed_bins: np.ndarray, probabilities: np.ndarray) -> float:
    """Chi-square of bin counts against exact probabilities (bins with < 5 expected pooled)."""
    observed = np.bincount(observed_bins, minlength=probabilities.size).astype(float)
    assert observed[probabilities == 0].sum() == 0, "a bin of probability zero was drawn"
    expected = probabilities * observed.sum()
    small = expected < 5
    if small.any():
        observed = np.append(observed[~small], observed[small].sum())
        expected = np.append(expected[~small], expected[small].sum())
        keep = expected > 0
        observed, expected = observed[keep], expected[keep]
    if observed.size < 2:
        return 1.0
    p_value = float(chisquare(observed, expected).pvalue)
    assert p_value > P_MIN, f"chi-square p = {p_value:.2e}"
    return p_value


def zero_bin(edges: np.ndarray) -> int:
    return int(np.flatnonzero((edges[:-1] < 0) & (edges[1:] > 0))[0])


# --- a synthetic model of another shape --------------------------------------------------


def block(rng: np.random.Generator, r: int, q: int, zeros: bool = False) -> list[float]:
    counts = rng.integers(1, 60, size=(r, q)).astype(float)
    if zeros:
        counts[rng.random((r, q)) < 0.2] = 0.0
    return list(counts.ravel(order="F"))


def write_model(
    path: Path,
    *,
    seed: int = 0,
    zero_rates_only: bool = False,
    drop: str | None = None,
    edit: tuple[str, str] | None = None,
) -> Path:
    """A model with three domains, no airspace class, six layers and 3/5/3 rate bins.

    Initial: G -> L, {G, L} -> v, v -> dv, L -> dh, {v, dh} -> dpsi. Transition:
    dv(t+1) <- {v, dv(t)}; dh(t+1) <- {L, dh(t)}; dpsi(t+1) <- {dpsi(t), dh(t+1)}.
    """
    rng = np.random.default_rng(seed)
    labels = ["G", "L", "v", "\\dot v", "\\dot h", "\\dot \\psi"]
    r = [3, 6, 3, 3, 5, 3]
    parents = [[], [0], [0, 1], [2], [1], [2, 4]]
    t_parents: list[list[int]] = [[] for _ in range(6)] + [[2, 3], [1, 4], [5, 7]]
    t_r = [*r, 3, 5, 3]
    zero = {3: 1, 4: 2, 5: 1}  # index of the zero bin of each rate

    def q(ps: list[int], rr: list[int]) -> int:
        return int(np.prod([rr[p] for p in ps]))

    initial: list[float] = []
    for i in range(6):
        counts = block(rng, r[i], q(parents[i], r))
        if zero_rates_only and i in zero:
            counts = [0.0] * len(counts)
            for j in range(q(parents[i], r)):
                counts[j * r[i] + zero[i]] = 10.0
        initial += counts
    transition: list[float] = []
    for k, i in ((6, 3), (7, 4), (8, 5)):
        counts = block(rng, t_r[k], q(t_parents[k], t_r), zeros=True)
        if zero_rates_only:
            counts = [0.0] * len(counts)
            for j in range(q(t_parents[k], t_r)):
                counts[j * t_r[k] + zero[i]] = 10.0
        transition += counts

    def graph(ps: list[list[int]]) -> list[str]:
        m = len(ps)
        return [" ".join("1" if p in ps[j] else "0" for j in range(m)) for p in range(m)]

    t_labels = ["G", "L", "v", "\\dot v(t)", "\\dot h(t)", "\\dot \\psi(t)"]
    t_labels += ["\\dot v(t+1)", "\\dot h(t+1)", "\\dot \\psi(t+1)"]
    sections = {
        "labels_initial": [", ".join(f'"{x}"' for x in labels)],
        "G_initial": graph(parents),
        "r_initial": [" ".join(map(str, r))],
        "N_initial": [" ".join(f"{c:g}" for c in initial)],
        "labels_transition": [", ".join(f'"{x}"' for x in t_labels)],
        "G_transition": graph(t_parents),
        "r_transition": [" ".join(map(str, t_r))],
        "N_transition": [" ".join(f"{c:g}" for c in transition)],
        "boundaries": [
            "*",
            "50 200 400 700 1000 1500 2500",
            "20 60 100 140",
            "-1 -0.2 0.2 1",
            "-1000 -500 -100 100 500 1000",
            "-3 -1 1 3",
        ],
        "resample_rates": ["0 0.01 0.01 0.05 0.05 0.1"],
    }
    lines: list[str] = []
    for name, content in sections.items():
        if name == drop:
            continue
        lines.append(f"# {name}")
        lines += content
    text = "\n".join(lines) + "\n"
    if edit is not None:
        text = text.replace(*edit, 1)
    path.write_text(text)
    return path


# --- tests -------------------------------------------------------------------------------


def test_shipped_models_by_name_stem_and_path() -> None:
    for name, filename in SHIPPED_MODELS.items():
        by_name = load_encounter_model(name)
        assert by_name.name == name
        assert load_encounter_model(Path(filename).stem).name == name
        assert by_name.path.is_file()
        by_path = read_encounter_model(by_name.path)
        assert by_path.name == Path(filename).stem
        assert by_path.n_layers == 4
        assert by_path.layer_bounds_ft[0] == (50.0, 500.0)
        assert by_path.speed_bounds_kt == (0.0, 300.0)
    assert "BSD 2-Clause" in (model_directory() / "LICENSE").read_text()
    assert "ATC-345" in (model_directory() / "README.md").read_text()


@pytest.mark.parametrize("name", list(SHIPPED_MODELS))
@pytest.mark.parametrize("layer", [None, 1, 3])
def test_initial_bins_match_the_exact_marginals(name: str, layer: int | None) -> None:
    model = load_encounter_model(name)
    states = sample_initial_states(model, SAMPLES, np.random.default_rng(11), layer)
    labels = ["v", "\\dot h", "\\dot \\psi"] + (["L"] if layer is None else [])
    for label in labels:
        column = model.initial.labels.index(label)
        assert_matches(states.bins[:, column], exact_marginal(model.path, label, layer))
    if layer is not None:
        assert (states.bins[:, model.roles["layer"]] == layer - 1).all()


def test_exact_marginals_agree_with_the_raw_counts() -> None:
    # The shipped initial network is complete, so each variable's block summed over its
    # parents' configurations is its marginal count: a check on the einsum itself.
    path = load_encounter_model("fwse-1200exclude").path
    _labels, joint = exact_initial_joint(path)
    counts = np.array(read_sections(path)["N_initial"][0].split(), dtype=float)
    r = [5, 4, 4, 8]  # G, A, L, v: blocks of sizes 5, 20, 80, 640
    start = 5 + 20 + 80
    v_counts = counts[start : start + 640].reshape((r[3], -1), order="F").sum(axis=1)
    np.testing.assert_allclose(exact_marginal(path, "v"), v_counts / v_counts.sum(), rtol=1e-9)
    assert joint.sum() == pytest.approx(1.0)


def test_zero_bins_give_exactly_level_straight_constant_speed() -> None:
    model = load_encounter_model("rotorcraft")
    dt = 0.1
    batch = sample_tracks(model, 60, 60.0, np.random.default_rng(3), dt_s=dt)
    zero = [zero_bin(model.edges(role)) for role in RATE_ROLES]
    found = [0, 0, 0]
    for index in range(len(batch)):
        track = batch.track(index)
        velocity, z = track.velocities_mps, track.positions_m[:, 2]
        speed = np.hypot(velocity[:, 0], velocity[:, 1])
        heading = np.arctan2(velocity[:, 0], velocity[:, 1])
        for second in range(track.rate_bins.shape[0] - 1):
            rows = slice(round(second / dt), round((second + 1) / dt) + 1)
            bins, rates = track.rate_bins[second], track.rates_si[second]
            for j in range(3):
                assert (rates[j] == 0.0) == (bins[j] == zero[j])
            if bins[0] == zero[0]:
                found[0] += 1
                assert np.ptp(speed[rows]) <= 1e-9
            if bins[1] == zero[1]:
                found[1] += 1
                assert (z[rows] == z[rows][0]).all()
                assert (velocity[rows, 2][:-1] == 0.0).all()
            if bins[2] == zero[2] and speed[rows].min() > 1.0:
                found[2] += 1
                assert np.ptp(heading[rows]) <= 1e-12
    assert min(found) > 100


def test_a_model_of_only_zero_rates_flies_level_straight_at_constant_speed(
    tmp_path: Path,
) -> None:
    path = write_model(tmp_path / "calm.txt", zero_rates_only=True)
    track = sample_track(path, np.random.default_rng(0), 90.0, heading_rad=0.5)
    velocity = track.velocities_mps
    assert (velocity == velocity[0]).all()
    assert velocity[0, 2] == 0.0
    assert (track.positions_m[:, 2] == track.positions_m[0, 2]).all()
    assert math.atan2(velocity[0, 0], velocity[0, 1]) == pytest.approx(0.5, abs=1e-12)
    np.testing.assert_allclose(
        track.positions_m[-1, :2], 90.0 * velocity[0, :2], rtol=1e-9, atol=1e-6
    )


def test_rates_lie_inside_their_bins() -> None:
    model = load_encounter_model("fwse-1200only")
    batch = sample_tracks(model, 100, 120.0, np.random.default_rng(4))
    for j, role in enumerate(RATE_ROLES):
        edges = model.edges(role) * TO_SI[role]
        bins, rates = batch.rate_bins[..., j], batch.rates_si[..., j]
        assert (rates >= edges[bins] - 1e-12).all()
        assert (rates <= edges[bins + 1] + 1e-12).all()


@pytest.mark.parametrize("name", list(SHIPPED_MODELS))
@pytest.mark.parametrize("speed_limits", ["conditional", "model"])
def test_speed_and_altitude_stay_inside_the_model_bounds(name: str, speed_limits: str) -> None:
    model = load_encounter_model(name)
    batch = sample_tracks(
        model, 200, 300.0, np.random.default_rng(5), dt_s=0.5, speed_limits=speed_limits
    )
    speed = np.hypot(batch.velocities_mps[..., 0], batch.velocities_mps[..., 1])
    low, high = (b * TO_SI["speed"] for b in model.speed_bounds_kt)
    assert speed.min() >= low - 1e-9
    assert speed.max() <= high + 1e-9
    z = batch.positions_m[..., 2]
    low_z, high_z = (b * TO_SI["layer"] for b in model.altitude_scope_ft)
    assert z.min() >= low_z - 1e-9
    assert z.max() <= high_z + 1e-9
    assert np.isfinite(batch.positions_m).all()
    assert np.isfinite(batch.velocities_mps).all()


def test_a_model_with_other_bins_layers_and_graph_is_read_and_sampled(tmp_path: Path) -> None:
    path = write_model(tmp_path / "other_v9.txt", seed=2)
    model = read_encounter_model(path)
    assert model.name == "other_v9"
    assert model.initial.labels == ("G", "L", "v", "\\dot v", "\\dot h", "\\dot \\psi")
    assert model.initial.bins == (3, 6, 3, 3, 5, 3)
    assert model.n_layers == 6
    assert model.layer_bounds_ft[-1] == (1500.0, 2500.0)
    assert model.roles == {
        "layer": 1,
        "speed": 2,
        "acceleration": 3,
        "vertical_rate": 4,
        "turn_rate": 5,
    }
    assert model.initial.parents[5] == (2, 4)
    assert model.transition.parents[8] == (5, 7)  # a (t+1) parent
    assert model.temporal_map == ((3, 6), (4, 7), (5, 8))
    states = sample_initial_states(model, SAMPLES, np.random.default_rng(6))
    for label in ("L", "v", "\\dot h", "\\dot \\psi"):
        column = model.initial.labels.index(label)
        assert_matches(states.bins[:, column], exact_marginal(path, label))
    conditioned = sample_initial_states(model, SAMPLES, np.random.default_rng(7), altitude_layer=6)
    assert_matches(conditioned.bins[:, 5], exact_marginal(path, "\\dot \\psi", layer=6))
    batch = sample_tracks(model, 50, 30.0, np.random.default_rng(8), altitude_layer=6)
    assert (batch.altitude_layers == 6).all()
    z0 = batch.positions_m[:, 0, 2]
    assert (z0 >= 1500 * 0.3048).all()
    assert (z0 <= 2500 * 0.3048).all()
    with pytest.raises(MuasInputError, match=r"altitude layer 7 is out of range.*6 layers"):
        sample_tracks(model, 1, 10.0, np.random.default_rng(0), altitude_layer=7)


@pytest.mark.parametrize(
    ("change", "section", "message"),
    [
        ({"drop": "boundaries"}, "boundaries", "is missing"),
        ({"drop": "N_transition"}, "N_transition", "is missing"),
        ({"edit": ("# N_initial\n", "# N_initial\n7 ")}, "N_initial", "counts, expected"),
        ({"edit": ("\n50 200 400", "\n50 400")}, "boundaries", "7 edges"),
        ({"edit": ("# r_initial\n3 6", "# r_initial\n3 x6")}, "r_initial", "'x6'"),
        (
            {"edit": ("# N_transition\n", "# N_transition\n12 abc ")},
            "N_transition",
            "line 29: value 2 is 'abc', not a number",
        ),
        ({"edit": ('"\\dot h", ', "")}, "labels_initial", "vertical rate"),
    ],
)
def test_a_malformed_file_is_refused_naming_file_and_section(
    tmp_path: Path, change: dict, section: str, message: str
) -> None:
    path = write_model(tmp_path / "broken.txt", **change)
    with pytest.raises(EncounterModelError) as caught:
        read_encounter_model(path)
    text = str(caught.value)
    assert str(path) in text
    assert f"section '# {section}'" in text
    assert message in text


def test_bad_requests_are_refused() -> None:
    rng = np.random.default_rng(0)
    with pytest.raises(MuasInputError, match="unknown encounter model 'glider'"):
        load_encounter_model("glider")
    with pytest.raises(MuasInputError, match="tracks must be at least 1"):
        sample_tracks("rotorcraft", 0, 10.0, rng)
    with pytest.raises(MuasInputError, match="duration must be a positive"):
        sample_tracks("rotorcraft", 1, 0.0, rng)
    with pytest.raises(MuasInputError, match="altitude layer 0 is out of range"):
        sample_track("rotorcraft", rng, 10.0, altitude_layer=0)


def test_one_track_for_the_suite() -> None:
    model = load_encounter_model("fwse-1200exclude")
    first = sample_track(model, np.random.default_rng(9), 20.0, altitude_layer=1, dt_s=0.1)
    again = sample_track(model, np.random.default_rng(9), 20.0, altitude_layer=1, dt_s=0.1)
    assert first.positions_m.shape == first.velocities_mps.shape == (201, 3)
    np.testing.assert_array_equal(first.positions_m, again.positions_m)
    np.testing.assert_allclose(first.times_s[[0, -1]], [0.0, 20.0])
    assert first.altitude_layer == 1
    assert 50 * 0.3048 <= first.positions_m[0, 2] <= 500 * 0.3048
    placed = sample_track(
        model, np.random.default_rng(1), 5.0, heading_rad=math.pi / 2, start_east_north_m=(100, -5)
    )
    np.testing.assert_allclose(placed.positions_m[0, :2], [100.0, -5.0])
    assert placed.velocities_mps[0, 1] == pytest.approx(0.0, abs=1e-9)
    assert placed.velocities_mps[0, 0] > 0
    # Positions follow the velocities (trapezoidal integration).
    steps = np.diff(first.positions_m[:, :2], axis=0)
    mean_velocity = 0.5 * (first.velocities_mps[1:, :2] + first.velocities_mps[:-1, :2]) * 0.1
    np.testing.assert_allclose(steps, mean_velocity, atol=1e-9)


@pytest.mark.parametrize("name", list(SHIPPED_MODELS))
def test_one_track_rates_are_the_batch_form_of_one_row(name: str) -> None:
    # sample_rates flies one track on Python numbers (every campaign run draws one): it
    # must be the vectorised form's track exactly, draw for draw.
    from muas.data.encounter_model.tracks import _sample_rates_batch

    model = load_encounter_model(name)
    for seed in range(12):
        initial = sample_initial_states(model, 1, np.random.default_rng(seed))
        one = sample_rates(model, initial, 240, np.random.default_rng(100 + seed))
        batch = _sample_rates_batch(model, initial, 240, np.random.default_rng(100 + seed))
        assert np.array_equal(one[0], batch[0])
        assert np.array_equal(one[1], batch[1])
        assert np.any(np.diff(one[1], axis=1) != 0)  # the rates do change over 240 s
