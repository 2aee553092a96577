"""Collision risk from forecasts and their uncertainty (paper §2.2).

Public API::

    from muas.risk import TdcEstimator, TdcSettings, GaussianReference, forecast_path
"""

from muas.risk.base import RiskEstimator
from muas.risk.reference import GaussianReference
from muas.risk.tdc import Cones, RiskEstimate, TdcEstimator, TdcSettings, build_cones, sample_cones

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
