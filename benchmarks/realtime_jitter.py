"""Jitter of the real-time pacer on this machine, without any simulation work (run by hand).

One :class:`~crane_cosim.master.engine.slave.MockSlave` that does nothing, stepped every
``--step`` seconds for ``--duration`` simulated seconds, paced by
:class:`~crane_cosim.master.engine.pacing.Pacer` at ``--factor``: what is left is the cost
of the engine's loop and the sleep's wake-up error. Prints the pacer's report
as JSON (the paper scenario's figures come from ``crane-cosim run --real-time``).

    python -m benchmarks.realtime_jitter [--duration 10] [--step 0.001] [--factor 1]
"""

from __future__ import annotations

import argparse
import json
import os
import sys

from crane_cosim.master.engine import Execution
from crane_cosim.master.engine.pacing import Pacer
from crane_cosim.master.engine.slave import MockSlave


def main(argv: list[str] | None = None) -> int:
    """Run the idle paced system and print the report."""
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--duration", type=float, default=10.0, help="simulated time [s]")
    ap.add_argument("--step", type=float, default=1e-3, help="base step [s]")
    ap.add_argument("--factor", type=float, default=1.0, help="real-time factor")
    args = ap.parse_args(argv)
    pacer = Pacer(args.factor)
    idle = MockSlave("idle", outputs={"y": 0.0})
    ex = Execution([idle], [], stop_time=args.duration, base_step=args.step, observers=[pacer])
    with ex:
        ex.run()
    rep = pacer.report()
    rep["load_average_1min"] = os.getloadavg()[0]
    json.dump(rep, sys.stdout, indent=1)
    print()
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
