#!/usr/bin/env bash
# Build CranePlantNative.fmu, AntiSwayControllerNative.fmu (and CranePlantQfmu.fmu when
# qfmu is installed).
# Usage: native/build.sh [OUT_DIR]        (default: fmus/build)
# Needs gcc and the project's virtualenv (FMPy's FMI 2.0 headers, the declarations
# in fmus/crane_plant.py, fmus/anti_sway_controller.py). Running the FMUs needs neither.
set -euo pipefail
cd "$(dirname "$0")/.."
PY="${PYTHON:-.venv/bin/python}"
exec "$PY" -m native.build "${1:-fmus/build}"
