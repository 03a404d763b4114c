#!/usr/bin/env bash
# Sets everything up on a fresh machine, then runs the linter and the test suite.
set -euo pipefail
cd "$(dirname "$0")/.."
scripts/setup.sh test,crosscheck,sweep
# qfmu pins old numpy/scipy: it gets its own environment (.venv-qfmu), used only
# to cross-check the linear plant.
[ -x .venv-qfmu/bin/python ] || PYTHON_BASE="${PYTHON:-python3}" bash native/install_qfmu.sh
.venv/bin/ruff check .
# tiny matrices: BLAS threads only contend on a 2-core machine
export OPENBLAS_NUM_THREADS="${OPENBLAS_NUM_THREADS:-1}" OMP_NUM_THREADS="${OMP_NUM_THREADS:-1}"
# two pytest-xdist workers (the suite's target machine has 2 cores); a file's tests stay
# on one worker, so module fixtures (FMU builds, paper runs) run once; files are handed
# out longest first (tests/conftest.py); TEST_WORKERS=0: serial
.venv/bin/python -m pytest -q -n "${TEST_WORKERS:-2}" --dist loadfile --no-loadscope-reorder "$@"
