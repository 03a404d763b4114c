#!/usr/bin/env bash
# Optional: install qfmu (used only to cross-check the linear plant) into its OWN
# virtualenv, .venv-qfmu/ at the repository root: qfmu 0.2.9 pins numpy 1.24.4 and
# scipy 1.10.1, which must not replace the project's. native.build.qfmu_python()
# finds it there (or via $CRANE_QFMU_PYTHON).
# Alternative that also works here: pip install --no-deps qfmu==0.2.9 jinja2 click
# annotated-types (qfmu runs with numpy 2.x / scipy 1.17 as far as we use it).
set -euo pipefail
cd "$(dirname "$0")/.."
PY="${PYTHON_BASE:-python3}"
"$PY" -m venv .venv-qfmu
.venv-qfmu/bin/pip install --quiet "qfmu==0.2.9"
.venv-qfmu/bin/python -c "import qfmu; print('qfmu', qfmu.__version__, 'in .venv-qfmu')"
