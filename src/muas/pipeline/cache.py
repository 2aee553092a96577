"""Stage keys: a stage whose settings, seed and inputs are unchanged is reused, not rerun."""

from __future__ import annotations

import hashlib
import json
from pathlib import Path
from typing import Any

from muas import __version__
from muas.pipeline.files import write_text


class StageCache:
    """Stage keys in ``out/.cache``: a stage is reused when its key and outputs are there."""

    def __init__(self, out: Path) -> None:
        self.folder = Path(out) / ".cache"

    @staticmethod
    def key(*parts: Any) -> str:
        """A short hash of ``parts`` (JSON, ``str`` for the rest) and the muas version."""
        text = json.dumps([__version__, *parts], sort_keys=True, default=str)
        return hashlib.sha256(text.encode()).hexdigest()[:16]

    def load(self, name: str, key: str, outputs: list[Path]) -> dict[str, Any] | None:
        """The record stored for stage ``name`` if its key is ``key`` and every output exists."""
        path = self.folder / f"{name}.json"
        if not path.exists() or not all(p.exists() for p in outputs):
            return None
        record: dict[str, Any] = json.loads(path.read_text(encoding="utf-8"))
        return record if record.get("key") == key else None

    def store(self, name: str, key: str, data: dict[str, Any]) -> None:
        """Remember that stage ``name`` finished under ``key``, with ``data`` for the summary."""
        write_text(
            self.folder / f"{name}.json", json.dumps({"key": key, **data}, default=str, indent=1)
        )
