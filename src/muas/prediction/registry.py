"""The predictor registry: every predictor's name, which are learned, how each is built.

Physical predictors (``cv``, ``ctr``, ``blend``, ``ekf``) need no training: without a
model directory they are built with the built-in prior RMSE(t) of
:mod:`muas.prediction.priors`. Learned ones (``cnn``, ``lstm``, ``ekf-lstm``)
come from a model directory written by ``muas train``
(:func:`muas.prediction.store.load_bundle`), which also holds the physical
ones calibrated on its own validation split. Every CLI choice of a predictor
name and every default comes from here.

Importing this module does not import PyTorch; building a learned predictor does.
"""

from __future__ import annotations

import json
from collections.abc import Collection
from pathlib import Path

from muas.errors import MuasInputError
from muas.prediction.base import Predictor
from muas.prediction.priors import physical_predictor

PHYSICAL = ("cv", "ctr", "blend", "ekf")
"""Predictors built from their name alone."""
PRIOR_ONLY = ("blend",)
"""Physical predictors that model directories do not hold (Table 2 keeps SPEC's six
models): always built with their built-in prior RMSE(t), with or without one."""
LEARNED = ("cnn", "lstm", "ekf-lstm")
"""Predictors that need a model directory (``muas train``)."""
PREDICTORS = (*PHYSICAL, *LEARNED)
"""Every predictor name, in the order of Table 2's columns (Table 2 has all but
:data:`PRIOR_ONLY`)."""
NETWORKS = ("cnn", "lstm")
"""The learned predictors that ``muas train`` trains as networks (the EKF–LSTM
is fitted on the trained LSTM)."""
DEFAULT_WITHOUT_MODEL = "ctr"
"""The default predictor when no model directory is given."""
DEFAULT_PREFERENCE = ("ekf-lstm", "lstm", "cnn")
"""With a model directory, the default is the first of these it holds."""


def is_learned(name: str) -> bool:
    """Whether ``name`` needs a model directory."""
    return name in LEARNED


def check_predictor_name(name: str, where: str = "") -> str:
    """``name`` if it is a predictor name.

    Args:
        where: what the name was given in (e.g. ``"method 'mpc:cv'"``), for the error.

    Raises:
        MuasInputError: an unknown name; the message lists the choices.
    """
    if name not in PREDICTORS:
        context = f" in {where}" if where else ""
        raise MuasInputError(
            f"unknown predictor {name!r}{context} (choose from {', '.join(PREDICTORS)})"
        )
    return name


def default_predictor_name(available: Collection[str] | None) -> str:
    """The default predictor: ``ctr`` without a model directory (``available`` None),
    else the first of ekf-lstm, lstm, cnn that the directory holds.

    Args:
        available: the names a model directory holds, or None when there is none.

    Raises:
        MuasInputError: the directory holds no learned predictor.
    """
    if available is None:
        return DEFAULT_WITHOUT_MODEL
    for name in DEFAULT_PREFERENCE:
        if name in available:
            return name
    raise MuasInputError(
        f"the model directory holds no learned predictor ({', '.join(DEFAULT_PREFERENCE)}); "
        f"it has {', '.join(available) or 'none'}"
    )


def available_predictors(model_dir: str | Path) -> tuple[str, ...]:
    """The predictor names a model directory holds, read from its ``config.json``
    (without PyTorch: a campaign's parent process resolves defaults with it).

    Raises:
        MuasInputError: no model directory there, or an unreadable config.
    """
    config = Path(model_dir) / "config.json"
    try:
        calibration = json.loads(config.read_text(encoding="utf-8"))["calibration"]
    except FileNotFoundError as error:
        raise MuasInputError(f"{model_dir}: not a model directory (no config.json)") from error
    except (json.JSONDecodeError, KeyError, TypeError, UnicodeDecodeError) as error:
        raise MuasInputError(f"{config}: not a muas model config ({error})") from error
    return tuple(name for name in PREDICTORS if name in calibration)


def build_predictor(name: str | None, model_dir: str | Path | None = None) -> Predictor:
    """The predictor ``name`` (None: :func:`default_predictor_name`'s choice).

    Without ``model_dir`` a physical predictor is built with its prior RMSE(t);
    with one, the directory's predictor of that name is loaded (the physical
    ones there are calibrated on the directory's validation split), but for the
    :data:`PRIOR_ONLY` ones, which are always built with their prior.

    Raises:
        MuasInputError: an unknown name, a learned name without a model
            directory, or a name the directory does not hold.
        ModelDirError: an unreadable model directory.
    """
    if name is not None:
        check_predictor_name(name)
    if model_dir is None or name in PRIOR_ONLY:
        chosen = name or default_predictor_name(None)
        if is_learned(chosen):
            raise MuasInputError(
                f"predictor {chosen!r} is learned: give --model-dir DIR (from 'muas train')"
            )
        return physical_predictor(chosen)
    # Imported here, not at the top, so that the registry stays free of PyTorch:
    # the campaign's parent process and the physical predictors never need it.
    from muas.prediction.store import load_bundle

    predictors = load_bundle(model_dir).predictors
    chosen = name or default_predictor_name(predictors)
    if chosen not in predictors:
        raise MuasInputError(
            f"{model_dir} has no {chosen!r} model (it has {', '.join(predictors)})"
        )
    return predictors[chosen]
