"""The method catalogue (SPEC §8): avoidance configurations and their in-loop predictor.

A method name is ``BASE[:PREDICTOR]``: ``none``, ``mpc``, ``vo-mpc`` (the
paper's: VO within 75 m), ``vo-mpc-alert`` (VO from the alert on), ``mpc-long``
(plain MPC, the longer horizon), ``risk-mpc`` (a plan over the predictor's
horizon with chance constraints from the forecast's spread, tracked by VO-MPC;
:mod:`muas.control.risk_mpc`); the suffix names the intruder predictor in
the loop (default: the registry's default for the model directory given,
:func:`muas.prediction.registry.default_predictor_name`). A name is parsed
once (:func:`parse_method`) and resolved against the model directory once
(:func:`resolve_method`); runs carry the resolved :class:`Method`.
"""

from __future__ import annotations

from collections.abc import Collection
from dataclasses import dataclass, replace
from functools import cache
from pathlib import Path
from typing import TYPE_CHECKING

from muas.errors import MuasInputError
from muas.prediction.base import Predictor
from muas.prediction.priors import SpreadKind, physical_predictor
from muas.prediction.registry import (
    available_predictors,
    check_predictor_name,
    default_predictor_name,
    is_learned,
)
from muas.safety.monitor import Activation

if TYPE_CHECKING:  # the bundle's module imports PyTorch: workers load it only when needed
    from muas.prediction.pipeline import ModelBundle

BASE_METHODS = ("none", "mpc", "vo-mpc", "vo-mpc-alert", "mpc-long", "risk-mpc")
"""SPEC §8 method names; a ``:PREDICTOR`` suffix picks the intruder predictor."""


@dataclass(frozen=True)
class Method:
    """A parsed method name: avoidance configuration and in-loop predictor."""

    name: str
    """As given, e.g. ``vo-mpc-alert:cv``."""
    base: str
    """One of :data:`BASE_METHODS`."""
    predictor: str | None
    """The in-loop predictor; None until resolved (:func:`resolve_method`) when the
    name has no suffix."""

    @property
    def controller(self) -> str | None:
        """The controller (``mpc``, ``vo-mpc`` or ``risk-mpc``), None for ``none``."""
        controllers = {"none": None, "risk-mpc": "risk-mpc"}
        if self.base in controllers:
            return controllers[self.base]
        return "vo-mpc" if "vo" in self.base else "mpc"

    @property
    def activation(self) -> Activation:
        """When the VO row applies: within the VO range (paper) or from the alert on."""
        return "alert" if self.base in ("vo-mpc-alert", "risk-mpc") else "range"

    @property
    def long_horizon(self) -> bool:
        """Plans over the longer horizon (``mpc-long``)."""
        return self.base == "mpc-long"


def parse_method(name: str) -> Method:
    """``vo-mpc``, ``mpc-long:cv``, ... (SPEC §8); unknown parts are a :class:`MuasInputError`."""
    base, _, predictor = name.strip().partition(":")
    if base not in BASE_METHODS:
        raise MuasInputError(f"unknown method {base!r} (choose from {', '.join(BASE_METHODS)})")
    if predictor:
        check_predictor_name(predictor, f"method {name.strip()!r}")
    return Method(name.strip(), base, predictor or None)


def resolve_method(method: Method, model_dir: str | Path | None) -> Method:
    """``method`` with its in-loop predictor named: its suffix, else the registry's default
    for ``model_dir`` (the trained EKF-LSTM when there, else ``ctr`` without a directory).

    Only a name without a suffix reads ``model_dir`` (its config); whether a named
    learned model is really there is checked when it is loaded
    (:func:`in_loop_predictor`), so in a campaign that fails the runs, not the campaign.
    """
    if method.predictor is not None:
        return method
    available: Collection[str] | None = (
        None if model_dir is None else available_predictors(model_dir)
    )
    return replace(method, predictor=default_predictor_name(available))


@cache
def _learned(model_dir: str) -> ModelBundle:
    # One load per worker process: a bundle is read once, then reused by every run.
    import torch

    from muas.prediction.store import load_bundle

    # One thread per worker: the campaign's parallelism is its processes.
    torch.set_num_threads(1)
    return load_bundle(model_dir)


def in_loop_predictor(
    method: Method, model_dir: str | Path | None, spread: SpreadKind = "averaged"
) -> Predictor:
    """The resolved method's predictor, built (physical, with the ``spread`` prior) or
    loaded once per process (learned, with its directory's averaged, per-window or
    per-window-hv spread)."""
    name = method.predictor or resolve_method(method, model_dir).predictor
    assert name is not None  # resolve_method always names one
    if is_learned(name):
        if model_dir is None:
            raise MuasInputError(f"method {method.name!r} needs --model-dir")
        bundle = _learned(str(model_dir))
        if name not in bundle.predictors:
            raise MuasInputError(f"{model_dir} has no {name!r} model")
        return bundle.predictor(name, spread)
    return physical_predictor(name, spread)
