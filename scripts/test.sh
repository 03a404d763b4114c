#!/usr/bin/env bash
# Sets everything up on a fresh machine, then runs the linter and the test suite.
set -euo pipefail
cd "$(dirname "$0")/.."
scripts/setup.sh test,crosscheck,sweep
.venv/bin/ruff check .
.venv/bin/python -m pytest -q "$@"
