"""Small real ADS-B sample shipped with muas (from the ``traffic`` library, MIT).

``rega_zh.json.gz``: 339 OpenSky state vectors of a Rega rescue helicopter
near Zurich (2019-05-24), at 1 s.
"""

from __future__ import annotations

from importlib.resources import files
from pathlib import Path


def sample_path(name: str = "rega_zh.json.gz") -> Path:
    """Path of a bundled sample file."""
    return Path(str(files("muas.data.samples").joinpath(name)))
