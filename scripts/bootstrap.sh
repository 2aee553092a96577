#!/usr/bin/env bash
# Set up muas in ./.venv. Usage: bash scripts/bootstrap.sh [--dev]
#   --dev  also the test tools (pytest, ruff, mypy), Ray, and Chromium for the report test
# Reproducible on CPU-only machines: constraints.txt pins the PyTorch CPU build.
set -euo pipefail
cd "$(dirname "$0")/.."

dev=0
[ "${1:-}" = "--dev" ] && dev=1

python=${PYTHON:-}
if [ -z "$python" ]; then
  for candidate in python3.11 python3.12 python3.13 python3; do
    if command -v "$candidate" >/dev/null 2>&1 &&
      "$candidate" -c 'import sys; sys.exit(not (3, 11) <= sys.version_info[:2] < (3, 14))'; then
      python=$candidate
      break
    fi
  done
fi
[ -n "$python" ] || { echo "bootstrap: Python 3.11-3.13 is needed" >&2; exit 1; }

[ -x .venv/bin/python ] || "$python" -m venv .venv
pip=(.venv/bin/python -m pip --disable-pip-version-check -q)
if [ "$dev" = 1 ]; then
  "${pip[@]}" install -c constraints.txt -e ".[dev]"
else
  "${pip[@]}" install -c constraints.txt -e .
fi
# The report test drives Debian's Chromium (a browser test tools do not download).
if [ "$dev" = 1 ] && ! { command -v chromium >/dev/null && command -v chromedriver >/dev/null; }; then
  if command -v apt-get >/dev/null 2>&1 && [ "$(id -u)" = 0 ]; then
    echo "bootstrap: installing chromium and chromium-driver (apt)" >&2
    apt-get update -qq >/dev/null
    DEBIAN_FRONTEND=noninteractive apt-get install -y -qq chromium chromium-driver >/dev/null
  else
    echo "bootstrap: install chromium and chromium-driver for the report test" >&2
  fi
fi
echo "bootstrap: muas installed in .venv ($(.venv/bin/python --version))" >&2
