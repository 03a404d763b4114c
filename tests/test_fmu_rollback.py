"""A step that fails half-way leaves every adapter exactly as if it had not been tried.

fmus/_slave.py rolls a failed step back from a checkpoint (every 64 steps) plus a
journal of the inputs, instead of deep-copying the core before every step. The
script steps each adapter beside an identical twin, injects failures after the
core has stepped at several points of the checkpoint cycle, and checks the next
200 steps equal the twin's (with sensor noise and dropouts, so the random
generators' state is covered too). It runs in a fresh subprocess (pythonfmu).
"""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]


def test_failed_steps_roll_back_exactly(built_fmus: Path) -> None:
    r = subprocess.run(
        [sys.executable, "-m", "tests.scripts.rollback_check"],
        cwd=ROOT,
        capture_output=True,
        text=True,
        timeout=300,
    )
    assert r.returncode == 0, r.stdout + r.stderr
    for name in ("plant", "sensor", "planner", "controller"):
        assert f"{name}: 7 injected failures, 200 steps identical to the twin" in r.stdout
