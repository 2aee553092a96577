"""Array types shared by every stage (one definition, imported everywhere)."""

from __future__ import annotations

import numpy as np
from numpy.typing import NDArray

FloatArray = NDArray[np.float64]
"""A float64 array; docstrings give its shape and units."""

__all__ = ["FloatArray"]
