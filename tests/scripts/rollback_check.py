"""Failed steps roll back exactly: each adapter stepped beside a twin that never failed.

Run by tests/test_fmu_rollback.py in a fresh subprocess. Failures are injected
after the core has stepped, at several points of the 64-step checkpoint cycle.
"""

from __future__ import annotations

import os
import sys
import tempfile
from pathlib import Path

FAIL_AT = {0, 1, 63, 64, 65, 130, 131}
INPUT = {"plant": "u_x", "sensor": "x_t", "planner": "x_t", "controller": "x_n"}


def main() -> None:
    """Check every adapter; print one line per adapter."""
    sys.argv = ["x"]
    from crane_cosim.master.ssp import write_ssp

    from benchmarks.cosim_speed import _adapters
    from crane_cosim.app.scenario import CraneScenario, crane_system

    d = Path(tempfile.mkdtemp())
    scenario = CraneScenario(stop_time=1.0, sensor_noise_std=0.01, dropout_prob=0.2)
    ssp = write_ssp(crane_system(scenario), d / "a.ssp")
    first, _ = _adapters(str(ssp))
    twin, _ = _adapters(str(ssp))
    for name in first:
        a, b = first[name], twin[name]
        h = 1e-3 if name in ("plant", "controller") else 0.05
        for n in range(200):
            for s in (a, b):  # vary an input so that every step changes the state
                v = next(x for x in s.VARIABLES if x.name == INPUT[name])
                s._set(v, 0.05 + 0.002 * n)
            if n in FAIL_AT:
                orig = a.step_core
                armed = [True]

                def boom(t, hh, u, orig=orig, armed=armed):
                    orig(t, hh, u)
                    if armed.pop() if armed else False:  # only the failing step
                        raise ValueError("injected failure after the core stepped")

                a.step_core = boom
                assert not a.do_step(n * h, h)
                del a.step_core
                assert a.outputs == b.outputs, (name, n, "outputs changed by a failed step")
            ra, rb = a.do_step(n * h, h), b.do_step(n * h, h)
            assert ra and rb, (name, n, ra, rb, [m.msg for m in a.log_queue[-3:]])
            assert a.outputs == b.outputs, (name, n)
        print(f"{name}: {len(FAIL_AT)} injected failures, 200 steps identical to the twin")
    sys.stdout.flush()
    os._exit(0)  # pythonfmu objects in this process: skip interpreter teardown


if __name__ == "__main__":
    main()
