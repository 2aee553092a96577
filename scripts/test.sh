#!/usr/bin/env bash
# Set up muas with its test tools and run the whole check: ruff, mypy, pytest.
# Usage: bash scripts/test.sh [--slow] [PYTEST ARGS...]
#   --slow  the nightly run: also the tests marked slow
set -euo pipefail
cd "$(dirname "$0")/.."
bash scripts/bootstrap.sh --dev

marker=(-m "not slow")
if [ "${1:-}" = "--slow" ]; then
  marker=(-m "slow or not slow")
  shift
fi
.venv/bin/ruff check src tests benchmarks
.venv/bin/mypy
.venv/bin/python -m pytest "${marker[@]}" "$@"
