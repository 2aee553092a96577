"""Compare two ``muas bench`` JSON files: median ratio per operation name.

Usage: python benchmarks/compare.py OLD.json NEW.json
"""

from __future__ import annotations

import json
import sys
from pathlib import Path


def main(old_path: str, new_path: str) -> None:
    old = {r["name"]: r for r in json.loads(Path(old_path).read_text())}
    new = {r["name"]: r for r in json.loads(Path(new_path).read_text())}
    print(f"{'operation':45s} {'old ms':>10s} {'new ms':>10s} {'new/old':>8s}")
    for name in sorted(old.keys() & new.keys()):
        a, b = old[name]["median_s"], new[name]["median_s"]
        print(f"{name:45s} {a * 1e3:10.3f} {b * 1e3:10.3f} {b / a:8.2f}")
    for name in sorted(new.keys() - old.keys()):
        print(f"{name:45s} {'-':>10s} {new[name]['median_s'] * 1e3:10.3f}")


if __name__ == "__main__":
    if len(sys.argv) != 3:
        sys.exit(__doc__)
    main(sys.argv[1], sys.argv[2])
