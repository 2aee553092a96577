"""Read an MIT Lincoln Laboratory uncorrelated encounter-model file.

The format (plain text, sections introduced by ``# name``) is described in
``src/muas/data/encounter_models/README.md`` and ``docs/encounter-model.md``.
Nothing here assumes the shipped files: the number of variables, bins, altitude
layers and geographic domains is read from the file. The variables muas needs
are found by label: ``L`` (altitude layer, ft AGL), ``v`` (true airspeed, kt),
``\\dot v`` (kt/s), ``\\dot h`` (ft/min) and ``\\dot \\psi`` (deg/s); any others
(``G``, ``A``, ...) are sampled as part of the network and otherwise unused.

Every problem is one :class:`EncounterModelError` naming the file and the
section (and the line where it helps).
"""

from __future__ import annotations

import itertools
import re
from collections.abc import Iterable
from dataclasses import dataclass
from functools import lru_cache
from importlib.resources import files
from pathlib import Path

import numpy as np

from muas.data.encounter_model.network import BayesianNetwork, topological_order
from muas.errors import MuasInputError
from muas.types import FloatArray

SECTIONS = (
    "labels_initial",
    "G_initial",
    "r_initial",
    "N_initial",
    "labels_transition",
    "G_transition",
    "r_transition",
    "N_transition",
    "boundaries",
    "resample_rates",
)
"""Every section a model file must have."""

SHIPPED_MODELS: dict[str, str] = {
    "fwse-1200exclude": "uncor_1200exclude_fwse_v1p2.txt",
    "fwse-1200only": "uncor_1200only_fwse_v1p2.txt",
    "rotorcraft": "uncor_1200exclude_rotorcraft_v1p2.txt",
}
"""Short name of each model shipped with muas -> its file in ``muas/data/encounter_models``."""

ROLES = {
    "layer": "L",
    "speed": "v",
    "acceleration": "\\dot v",
    "vertical_rate": "\\dot h",
    "turn_rate": "\\dot \\psi",
}
"""The variables muas needs, by the label the format gives them."""

_NEXT = re.compile(r"\(\s*t\s*\+\s*1\s*\)\s*$")
_NOW = re.compile(r"\(\s*t\s*\)\s*$")


class EncounterModelError(MuasInputError):
    """A file that is not a valid encounter model, or an unknown model name."""


@dataclass(frozen=True, eq=False)
class EncounterModel:
    """An encounter model read from a file (bins 0-based; units as in the file)."""

    name: str
    """Short name (``rotorcraft``, ...) for a shipped model, else the file's stem."""
    path: Path
    """The file it was read from."""
    initial: BayesianNetwork
    """The initial network: the state at the start of a track."""
    transition: BayesianNetwork
    """The dynamic network: the first ``initial.n_variables`` variables are the state
    at second t, the others the updated variables at t+1."""
    temporal_map: tuple[tuple[int, int], ...]
    """``(initial variable, transition variable)`` for each variable updated every second."""
    boundaries: tuple[FloatArray | None, ...]
    """Bin edges of each initial variable (``r_i + 1`` increasing values); None if categorical."""
    resample_rates: FloatArray
    """Per initial variable, the chance each second that its value is redrawn in its bin."""
    roles: dict[str, int]
    """Index in the initial network of each variable in :data:`ROLES`."""

    @property
    def n_layers(self) -> int:
        """Number of altitude layers (numbered 1..n_layers, lowest first)."""
        return self.initial.bins[self.roles["layer"]]

    def edges(self, role: str) -> FloatArray:
        """Bin edges of a role's variable, in the file's unit."""
        edges = self.boundaries[self.roles[role]]
        assert edges is not None  # checked when the file was read
        return edges

    @property
    def layer_bounds_ft(self) -> list[tuple[float, float]]:
        """(lower, upper) of each altitude layer, ft AGL."""
        edges = self.edges("layer")
        return [(float(lo), float(hi)) for lo, hi in itertools.pairwise(edges)]

    @property
    def altitude_scope_ft(self) -> tuple[float, float]:
        """Lowest and highest altitude the model covers, ft AGL."""
        edges = self.edges("layer")
        return float(edges[0]), float(edges[-1])

    @property
    def speed_bounds_kt(self) -> tuple[float, float]:
        """Lowest and highest true airspeed the model covers, kt."""
        edges = self.edges("speed")
        return float(edges[0]), float(edges[-1])

    def layer_description(self) -> str:
        """``1: 50-500 ft, 2: ...`` for messages."""
        return ", ".join(
            f"{k}: {lo:g}-{hi:g} ft" for k, (lo, hi) in enumerate(self.layer_bounds_ft, start=1)
        )


def model_directory() -> Path:
    """The folder of the shipped model files, their LICENSE and citation."""
    return Path(str(files("muas.data").joinpath("encounter_models")))


def shipped_model_names() -> tuple[str, ...]:
    return tuple(SHIPPED_MODELS)


def resolve_model(spec: str | Path) -> tuple[str, Path]:
    """``(name, path)`` of a model given by short name, file stem or file path.

    A shipped model's short name or file stem (case-insensitive) wins over a file
    of the same name in the current folder; write ``./NAME`` for the file.
    """
    text = str(spec).strip()
    key = text.lower()
    for name, filename in SHIPPED_MODELS.items():
        if key in (name, Path(filename).stem.lower(), filename.lower()):
            return name, model_directory() / filename
    path = Path(text).expanduser()
    if path.is_file():
        return path.stem, path
    known = ", ".join(SHIPPED_MODELS)
    if path.exists():
        raise EncounterModelError(f"{text}: not a file (give a model file or one of {known})")
    raise EncounterModelError(
        f"unknown encounter model {text!r}: give a model file (MIT LL format) or one of {known}"
    )


def load_encounter_model(spec: str | Path) -> EncounterModel:
    """The model named by ``spec`` (short name, file stem or path), read once and cached."""
    name, path = resolve_model(spec)
    try:
        stamp = path.stat().st_mtime_ns
    except OSError as exc:
        raise EncounterModelError(f"{path}: cannot read: {exc.strerror or exc}") from exc
    return _load_cached(str(path.resolve()), stamp, name)


@lru_cache(maxsize=8)
def _load_cached(path: str, stamp: int, name: str) -> EncounterModel:
    del stamp  # part of the cache key only: a changed file is read again
    return read_encounter_model(path, name=name)


def read_encounter_model(path: str | Path, name: str | None = None) -> EncounterModel:
    """Parse and check a model file; :class:`EncounterModelError` names what is wrong."""
    path = Path(path)
    try:
        text = path.read_text(encoding="utf-8")
    except (OSError, UnicodeDecodeError) as exc:
        reason = exc.strerror if isinstance(exc, OSError) and exc.strerror else exc
        raise EncounterModelError(f"{path}: cannot read as an encounter model: {reason}") from exc
    return _Parser(path, text).model(name or path.stem)


@dataclass(frozen=True)
class _Line:
    number: int
    text: str


class _Parser:
    def __init__(self, path: Path, text: str) -> None:
        self.path = path
        self.sections: dict[str, tuple[int, list[_Line]]] = {}
        current: list[_Line] | None = None
        for number, raw in enumerate(text.splitlines(), start=1):
            line = raw.strip()
            if line.startswith("#"):
                title = line.lstrip("#").strip()
                if title in self.sections:
                    raise self.error(title, f"appears twice (line {number})")
                current = []
                self.sections[title] = (number, current)
            elif line and current is not None:
                current.append(_Line(number, line))
            elif line:
                raise EncounterModelError(
                    f"{path}: line {number}: data before the first section; "
                    "is this an encounter-model file?"
                )
        missing = [s for s in SECTIONS if s not in self.sections]
        if missing:
            found = ", ".join(f"'# {s}'" for s in self.sections) or "none"
            raise EncounterModelError(
                f"{path}: section '# {missing[0]}' is missing "
                f"(missing: {', '.join(missing)}; found: {found})"
            )

    def error(self, section: str, message: str, line: int | None = None) -> EncounterModelError:
        where = f", line {line}" if line is not None else ""
        return EncounterModelError(f"{self.path}: section '# {section}'{where}: {message}")

    def lines(self, section: str) -> list[_Line]:
        header, lines = self.sections[section]
        if not lines:
            raise self.error(section, "is empty", header)
        return lines

    def numbers(self, section: str, lines: Iterable[_Line]) -> FloatArray:
        values: list[FloatArray] = []
        for line in lines:
            tokens = line.text.replace(",", " ").split()
            try:
                values.append(np.array(tokens, dtype=np.float64))
            except ValueError:
                for position, token in enumerate(tokens, start=1):
                    try:
                        float(token)
                    except ValueError:
                        raise self.error(
                            section, f"value {position} is {token!r}, not a number", line.number
                        ) from None
                raise  # pragma: no cover - every token parsed
            bad = ~np.isfinite(values[-1])
            if bad.any():
                position = int(np.flatnonzero(bad)[0]) + 1
                raise self.error(section, f"value {position} is not finite", line.number)
        return np.concatenate(values) if values else np.zeros(0)

    def labels(self, section: str) -> tuple[str, ...]:
        text = " ".join(line.text for line in self.lines(section))
        labels = tuple(label.strip() for label in re.findall(r'"([^"]*)"', text))
        if not labels:
            raise self.error(section, 'no quoted labels (expected "G", "A", "L", ...)')
        return labels

    def bins(self, section: str, n: int) -> tuple[int, ...]:
        lines = self.lines(section)
        values = self.numbers(section, lines)
        if values.size != n:
            raise self.error(
                section, f"{values.size} bin counts for {n} variables", lines[0].number
            )
        if (values < 1).any() or (values != np.round(values)).any():
            raise self.error(section, "bin counts must be positive integers", lines[0].number)
        return tuple(int(v) for v in values)

    def graph(self, section: str, n: int) -> tuple[tuple[int, ...], ...]:
        lines = self.lines(section)
        if len(lines) != n:
            raise self.error(section, f"{len(lines)} rows for {n} variables (expected {n}×{n})")
        rows = [self.numbers(section, [line]) for line in lines]
        for line, row in zip(lines, rows, strict=True):
            if row.size != n:
                raise self.error(section, f"{row.size} columns, expected {n}", line.number)
            if not np.isin(row, (0.0, 1.0)).all():
                raise self.error(section, "entries must be 0 or 1", line.number)
        matrix = np.array(rows, dtype=bool)
        parents = tuple(tuple(int(p) for p in np.flatnonzero(matrix[:, j])) for j in range(n))
        try:
            topological_order(parents)
        except ValueError:
            raise self.error(section, "the graph has a cycle (it must be acyclic)") from None
        return parents

    def counts(
        self,
        section: str,
        bins: tuple[int, ...],
        parents: tuple[tuple[int, ...], ...],
        stored: tuple[int, ...],
        optional: tuple[int, ...] = (),
    ) -> tuple[FloatArray | None, ...]:
        """Split the counts into one (r_i, q_i) block per variable in ``stored``.

        The variables in ``optional`` may also have blocks (before, in variable
        order); the file may store them or leave them empty.
        """
        lines = self.lines(section)
        values = self.numbers(section, lines)
        sizes = [
            bins[i] * int(np.prod([bins[p] for p in parents[i]], dtype=np.int64))
            for i in range(len(bins))
        ]
        needed = sum(sizes[i] for i in stored)
        everything = sum(sizes[i] for i in (*optional, *stored))
        if values.size not in (needed, everything):
            expected = f"{needed}" if needed == everything else f"{needed} (or {everything})"
            raise self.error(
                section,
                f"{values.size} counts, expected {expected} from the bins and the graph",
                lines[0].number,
            )
        if (values < 0).any():
            position = int(np.flatnonzero(values < 0)[0]) + 1
            raise self.error(section, f"count {position} is negative", lines[0].number)
        order = sorted(stored if values.size == needed else (*optional, *stored))
        blocks: list[FloatArray | None] = [None] * len(bins)
        start = 0
        for i in order:
            q = sizes[i] // bins[i]
            block = values[start : start + sizes[i]].reshape((bins[i], q), order="F")
            block.setflags(write=False)
            if i in stored:
                blocks[i] = block
            start += sizes[i]
        return tuple(blocks)

    def boundaries(
        self, bins: tuple[int, ...], labels: tuple[str, ...]
    ) -> tuple[FloatArray | None, ...]:
        section = "boundaries"
        lines = self.lines(section)
        if len(lines) != len(bins):
            raise self.error(section, f"{len(lines)} lines for {len(bins)} initial variables")
        out: list[FloatArray | None] = []
        for line, r, label in zip(lines, bins, labels, strict=True):
            if line.text == "*":
                out.append(None)
                continue
            edges = self.numbers(section, [line])
            if edges.size != r + 1:
                raise self.error(
                    section,
                    f"{label!r} has {r} bins, so {r + 1} edges, but the line has {edges.size}",
                    line.number,
                )
            if (np.diff(edges) <= 0).any():
                raise self.error(section, f"edges of {label!r} are not increasing", line.number)
            edges.setflags(write=False)
            out.append(edges)
        return tuple(out)

    def model(self, name: str) -> EncounterModel:
        labels = self.labels("labels_initial")
        roles = self._roles(labels)
        n = len(labels)
        bins = self.bins("r_initial", n)
        parents = self.graph("G_initial", n)
        initial = BayesianNetwork(
            labels, bins, parents, self.counts("N_initial", bins, parents, tuple(range(n)))
        )

        t_labels = self.labels("labels_transition")
        m = len(t_labels)
        t_bins = self.bins("r_transition", m)
        if m <= n:
            raise self.error(
                "labels_transition",
                f"{m} variables; expected the {n} initial ones followed by the (t+1) ones",
            )
        if t_bins[:n] != bins:
            raise self.error(
                "r_transition",
                f"the first {n} bin counts {t_bins[:n]} differ from r_initial {bins}",
            )
        for i in range(n):
            if _normal(t_labels[i]) != _normal(labels[i]):
                raise self.error(
                    "labels_transition",
                    f"variable {i + 1} is {t_labels[i]!r} but the initial network's is "
                    f"{labels[i]!r} (the first {n} must be the initial variables)",
                )
        temporal = self._temporal_map(labels, t_labels)
        for i, k in temporal:
            if t_bins[k] != bins[i]:
                raise self.error(
                    "r_transition",
                    f"{t_labels[k]!r} has {t_bins[k]} bins but {labels[i]!r} has {bins[i]}",
                )
        t_parents = self.graph("G_transition", m)
        updated = tuple(range(n, m))
        transition = BayesianNetwork(
            t_labels,
            t_bins,
            t_parents,
            self.counts("N_transition", t_bins, t_parents, updated, optional=tuple(range(n))),
        )

        boundaries = self.boundaries(bins, labels)
        for role, index in roles.items():
            if boundaries[index] is None:
                raise self.error(
                    "boundaries", f"{labels[index]!r} ({role}) must have bin edges, not '*'"
                )
        rates = self.numbers("resample_rates", self.lines("resample_rates"))
        if rates.size != n:
            raise self.error("resample_rates", f"{rates.size} rates for {n} initial variables")
        if ((rates < 0) | (rates > 1)).any():
            raise self.error("resample_rates", "rates are probabilities and must lie in [0, 1]")
        rates.setflags(write=False)
        return EncounterModel(
            name=name,
            path=self.path,
            initial=initial,
            transition=transition,
            temporal_map=temporal,
            boundaries=boundaries,
            resample_rates=rates,
            roles=roles,
        )

    def _roles(self, labels: tuple[str, ...]) -> dict[str, int]:
        normal = [_normal(label) for label in labels]
        roles: dict[str, int] = {}
        for role, label in ROLES.items():
            if _normal(label) not in normal:
                raise self.error(
                    "labels_initial",
                    f"no variable {label!r} ({role.replace('_', ' ')}); found {', '.join(labels)}",
                )
            roles[role] = normal.index(_normal(label))
        return roles

    def _temporal_map(
        self, labels: tuple[str, ...], t_labels: tuple[str, ...]
    ) -> tuple[tuple[int, int], ...]:
        """Pair each (t+1) variable with the initial variable it updates.

        By label (``X(t+1)`` updates ``X``); labels without ``(t+1)`` pair, in
        order, with the last initial variables.
        """
        n = len(labels)
        normal = [_normal(label) for label in labels]
        extra = t_labels[n:]
        if all(_NEXT.search(label) for label in extra):
            pairs = []
            for k, label in enumerate(extra, start=n):
                base = _normal(_NEXT.sub("", label))
                if base not in normal:
                    raise self.error(
                        "labels_transition",
                        f"{label!r} updates no initial variable "
                        f"(looked for {_NEXT.sub('', label).strip()!r})",
                    )
                pairs.append((normal.index(base), k))
        else:
            if len(extra) > n:
                raise self.error(
                    "labels_transition", f"{len(extra)} updated variables for {n} initial ones"
                )
            pairs = [(n - len(extra) + j, n + j) for j in range(len(extra))]
        updated = [i for i, _ in pairs]
        if len(set(updated)) != len(updated):
            raise self.error("labels_transition", "two (t+1) variables update the same variable")
        return tuple(pairs)


def _normal(label: str) -> str:
    """Compare labels without spaces, braces, a ``(t)`` suffix or case."""
    return re.sub(r"[\s{}]", "", _NOW.sub("", label)).lower()
