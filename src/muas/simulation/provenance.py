"""Intruders never come from what the in-loop predictor learned from (SPEC §9): by content.

A trajectory's *fingerprint* is the SHA-256 of its positions relative to its
first sample, rounded to the centimetre (int64, row-major), so the same flight
under another id, or moved as a whole, has the same fingerprint; another
flight (another seed, another sampling) does not.

What a model directory lets us check: ``split.json`` names the ids of the
train / val / test trajectories, and ``config.json``'s ``data`` may hold
``trajectory_fingerprints`` (id → fingerprint, :func:`table_fingerprints`).
The intruder table is checked against the train and validation trajectories
by fingerprint when the model directory holds them, else against the
training table when it is given (``--training-data``: its train / val ids
taken from ``split.json``, their content fingerprinted here). When neither is
available the content cannot be checked and :func:`check_intruders_unseen`
says so (it returns False); ids alone are never taken as proof either way.
"""

from __future__ import annotations

import json
from pathlib import Path

from muas.data.fingerprint import table_fingerprints, trajectory_fingerprint
from muas.data.table import TrajectoryTable
from muas.errors import MuasInputError

FINGERPRINT_KEY = "trajectory_fingerprints"
"""Key of ``config.json``'s ``data`` that may hold id → fingerprint of a model's data."""
DEFAULT_INTRUDER_SEED_OFFSET = 1_000_003
"""``muas campaign`` without ``--data`` generates its intruders with ``seed + this``, so
they are never the trajectories of ``muas generate --seed SEED`` (whose draws are seeded
by (seed, class, index): a smaller set with the same seed is a subset of a larger one)."""


def _learned_ids(model_dir: Path) -> tuple[set[str], dict[str, str] | None]:
    try:
        split = json.loads((model_dir / "split.json").read_text(encoding="utf-8"))
        config = json.loads((model_dir / "config.json").read_text(encoding="utf-8"))
    except (OSError, ValueError) as error:
        raise MuasInputError(
            f"{model_dir}: cannot read split.json / config.json: {error}"
        ) from error
    ids = {str(i) for part in ("train", "val") for i in split.get(part, [])}
    stored = config.get("data", {}).get(FINGERPRINT_KEY)
    if stored is None:
        return ids, None
    return ids, {str(k): str(v) for k, v in dict(stored).items() if str(k) in ids}


def check_intruders_unseen(
    intruders: TrajectoryTable,
    model_dir: str | Path,
    training: TrajectoryTable | None = None,
) -> bool:
    """Refuse intruders that are trajectories the model directory trained or validated on.

    Returns True when the content was checked (and no overlap was found), False when it
    could not be (no stored fingerprints and no ``training`` table).

    Raises:
        MuasInputError: an intruder trajectory has the content of a train / val one.
    """
    model_dir = Path(model_dir)
    ids, learned = _learned_ids(model_dir)
    if learned is None:
        if training is None:
            return False
        learned = table_fingerprints(training, ids)
        if ids and not learned:
            raise MuasInputError(
                f"--training-data holds none of the {len(ids)} train/val trajectories named "
                f"in {model_dir / 'split.json'}: it is not that model's training table"
            )
    by_content = {fp: traj_id for traj_id, fp in learned.items()}
    overlap = [
        (traj_id, by_content[fp])
        for traj_id, fp in table_fingerprints(intruders).items()
        if fp in by_content
    ]
    if overlap:
        first = ", ".join(f"{a} (= {b})" for a, b in overlap[:3])
        raise MuasInputError(
            f"{len(overlap)} intruder trajector{'y is' if len(overlap) == 1 else 'ies are'} "
            f"the same flight as a train/val trajectory of {model_dir}: {first}; "
            "give intruders the predictor never saw"
        )
    return True


__all__ = [
    "DEFAULT_INTRUDER_SEED_OFFSET",
    "FINGERPRINT_KEY",
    "check_intruders_unseen",
    "table_fingerprints",
    "trajectory_fingerprint",
]
