"""Collision risk from forecasts and their uncertainty (paper §2.2).

Public API::

    from muas.risk import TdcEstimator, TdcSettings, GaussianReference, RiskEstimate

Every estimator implements :class:`RiskEstimator` (:mod:`muas.risk.base`);
``muas.risk.encounter.encounter_risk`` runs one over two recorded trajectories.
"""

from muas.risk.base import RiskEstimate, RiskEstimator
from muas.risk.reference import GaussianReference
from muas.risk.tdc import Cones, TdcEstimator, TdcSettings, build_cones, sample_cones

__all__ = [
    "Cones",
    "GaussianReference",
    "RiskEstimate",
    "RiskEstimator",
    "TdcEstimator",
    "TdcSettings",
    "build_cones",
    "sample_cones",
]
