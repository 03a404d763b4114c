"""The ``crane-cosim`` command line: one short subcommand per task.

Every subcommand only wires library objects together; the Python API can do
all of it. Errors are one line on stderr and a non-zero exit code, never a
traceback.
"""

from __future__ import annotations

import argparse
import errno
import inspect
import json
import math
import sys
import warnings
from collections.abc import Callable, Sequence
from pathlib import Path

from crane_cosim.master.errors import (
    EXIT_FAULT,
    EXIT_INPUT,
    EXIT_INTERRUPTED,
    EXIT_NO_SUCCESS,
    EXIT_OK,
    FmuError,
    MasterError,
    OutputError,
)
from crane_cosim.master.numbers import plain_text
from crane_cosim.master.system import ALGORITHMS

__all__ = ["main"]

PAPER_TABLES = {
    "Table 2, Case 1 (2-DOF)": 39.38,
    "Table 2, Case 2 (2-DOF)": 31.58,
    "Table 3, feed-forward": 34.19,
    "Table 3, 2-DOF": 31.51,
}


def _cmd_build(args: argparse.Namespace) -> int:
    """Build the four FMUs."""
    from crane_cosim.fmus.build import build_all

    from .resources import build_dir, is_source_checkout

    fmi = int(getattr(args, "fmi", "2"))  # 3: pythonfmu3
    out = Path(args.out) if args.out else None
    if out is None and not is_source_checkout():  # installed: the user cache, where run looks
        out = build_dir() / ("fmi3" if fmi == 3 else "")
    for path in build_all(out, fmi=fmi):
        print(path)
    return 0


def _cmd_validate(args: argparse.Namespace) -> int:
    """List every problem of an FMU or SSP; the exit code is their number."""
    from crane_cosim.master.run import validate_file

    if args.against:
        return _validate_against(args)
    problems = validate_file(Path(args.file))
    for p in problems:
        print(p)
    if not problems:
        print(f"{args.file}: no problems")
    return min(len(problems), 255)


def _validate_against(args: argparse.Namespace) -> int:
    """``validate FMU --against BLOCK``: FMPy's problems, then every contract deviation."""
    from crane_cosim.fmus.contracts import CONTRACT_DIR
    from crane_cosim.master.contracts import validate_against
    from crane_cosim.master.run import validate_file

    problems = validate_file(Path(args.file))
    lines, refused = validate_against(Path(args.file), args.against, CONTRACT_DIR)
    for line in [*problems, *lines]:
        print(line)
    n = len(problems) + refused
    print(f"{args.file}: {n} problem(s), {len(lines) - refused} reported deviation(s)")
    return min(n, 255)


def _cmd_conformance(args: argparse.Namespace) -> int:
    """Check an FMU against a block contract, run it alone against the block's reference
    (docs/interfaces.md) and print pass or fail with the worst deviation; exit 0 pass,
    1 fail, 2 bad input.
    """
    from .conformance import run_conformance

    report = run_conformance(args.block, Path(args.fmu))
    for line in report.lines():
        print(line)
    return EXIT_OK if report.passed else 1


def _cmd_run(args: argparse.Namespace) -> int:
    """Run an SSP scenario; writes results.csv, summary.json and figures."""
    from crane_cosim.master.limits import Limits
    from crane_cosim.master.run import RunOptions

    from .resources import find_shipped_file
    from .run import run_scenario

    isolate: bool | tuple[str, ...] = False
    if args.isolate is not None:
        names = tuple(n.strip() for n in args.isolate.split(",") if n.strip())
        isolate = names or True
    opts = RunOptions(
        out_dir=Path(args.out) if args.out else None,
        algorithm=args.algorithm,
        swaps=tuple(args.swap or ()),
        stop_time=args.stop_time,
        step=args.step,
        progress=not args.quiet,
        plots=not args.no_plots,
        on_discard=args.on_error,
        on_nonfinite=args.on_error,
        isolate=isolate,
        step_timeout=args.step_timeout,
        strict_order=args.strict_order,
        settle_after_s=args.settle_after,
        interval=args.interval,
        limits=Limits.parse(args.limit or (), none=args.no_limits),
        real_time=args.real_time,
        real_time_tolerance=args.real_time_tolerance,
    )
    report = run_scenario(
        Path(args.scenario) if args.scenario else None,
        opts,
        layout=find_shipped_file(args.layout, "layouts") if args.layout else None,
    )
    s = report.summary
    if report.error is not None:
        print(f"crane-cosim run: error: {report.error}", file=sys.stderr)
    if "real_time" in s:
        print(s["real_time"]["message"])
    if s.get("system_kind") == "generic":
        print(generic_line(s))
    else:
        print(
            f"ended: {s.get('ended')}  reached_goal: {s.get('reached_goal')}  "
            f"transport_time_s: {_fmt(s.get('transport_time_s'))}  "
            f"max_swing_deg: {_fmt(s.get('max_swing_deg'))}  "
            f"collisions: {s.get('collisions')}"
        )
    print(outcome_line(s))
    if isinstance(report.error, OutputError):  # results could not be written: a fault
        return EXIT_FAULT
    if s.get("ended") in ("completed", "planner_done"):
        return EXIT_NO_SUCCESS if s.get("success") is False else EXIT_OK
    return EXIT_FAULT if isinstance(report.error, FmuError) else EXIT_INPUT


def generic_line(summary: dict[str, object]) -> str:
    """The figures line of a run of a system the crane app does not recognise.

    ``ended``, simulated time [s], base ticks, and per component its steps.
    """
    comps = summary.get("component_status")
    steps = ", ".join(
        f"{n} {c.get('steps')}" for n, c in (comps.items() if isinstance(comps, dict) else ())
    )
    return (
        f"ended: {summary.get('ended')}  sim_time_s: {_fmt(summary.get('sim_time_s'), 3)}  "
        f"ticks: {summary.get('steps')}  steps: {steps or '-'}"
    )


def outcome_line(summary: dict[str, object]) -> str:
    """The last line ``crane-cosim run`` prints: ``outcome: <outcome>[: <reason>]``.

    The outcome is one of ``crane_cosim.app.outcome.OUTCOMES`` (reached, stuck, time
    limit, collision, out of bounds) for a crane run; ``completed`` for a run
    without transport figures; ``fault`` or ``interrupted`` otherwise.
    """
    ended = summary.get("ended")
    if ended not in ("completed", "planner_done"):
        kind = summary.get("error_kind")
        return f"outcome: fault: {kind}" if ended == "error" and kind else f"outcome: {ended}"
    outcome, reason = summary.get("outcome"), summary.get("outcome_reason")
    if outcome is None and summary.get("system_kind") == "generic":
        return f"outcome: {ended}"
    if outcome is None:
        return "outcome: completed (no transport figures)"
    return f"outcome: {outcome}: {reason}" if reason else f"outcome: {outcome}"


def _fmt(v: object, digits: int = 2) -> str:
    if v is None:
        return "-"
    if isinstance(v, float):
        return "-" if math.isnan(v) else f"{v:.{digits}f}"
    return str(v)


def _cmd_export(args: argparse.Namespace) -> int:
    """Write SCENARIO as one .ssp: SystemStructure.ssd plus its FMUs and parameter files
    under resources/, sources relative; runs in crane-cosim, libcosim and Ecos from any folder.
    """
    from .export import export_scenario

    out = export_scenario(args.scenario, args.out, stop_time=args.stop_time, step=args.step)
    print(out)
    return EXIT_OK


def _cmd_layout(args: argparse.Namespace) -> int:
    """Layout files (docs/layouts.md): feasibility check and family layouts."""
    from .layout_file import layout_command

    if args.layout_command == "family":
        return int(layout_command("family", family=args.family, seed=args.seed))
    from .resources import find_shipped_file

    file = find_shipped_file(args.file, "layouts")
    return int(layout_command("check", file=file, margin=args.margin))


def _cmd_compare(args: argparse.Namespace) -> int:
    """Print transport time, peak and residual swing of runs side by side."""
    rows = []
    for d in args.dirs:
        path = Path(d) / "summary.json"
        try:
            s = json.loads(path.read_text())
        except FileNotFoundError as exc:
            raise MasterError(f"{path}: no such file (run 'crane-cosim run' first)") from exc
        except json.JSONDecodeError as exc:
            raise MasterError(f"{path}: not valid JSON ({exc.msg} at line {exc.lineno})") from exc
        rows.append((s.get("scenario", Path(d).name), s))
    keys = [
        ("transport time [s]", "transport_time_s"),
        ("peak swing X [deg]", "max_swing_x_deg"),
        ("peak swing Y [deg]", "max_swing_y_deg"),
        ("residual swing X [deg]", "residual_swing_x_deg"),
        ("residual swing Y [deg]", "residual_swing_y_deg"),
        ("final error [mm]", "final_error_mm"),
        ("min clearance [mm]", "min_clearance_mm"),
        ("collisions", "collisions"),
        ("reached goal", "reached_goal"),
        # issue 13 (docs/results.md, "Honest outcome")
        ("transport time, strict [s]", "transport_time_strict_s"),
        ("peak rope angle [deg]", "max_rope_angle_deg"),
        ("residual rope angle [deg]", "residual_rope_angle_deg"),
        ("bound violations", "bound_violations"),
        ("success", "success"),
        ("outcome", "outcome"),
    ]
    names = [name for name, _ in rows]
    width = max(24, *(len(n) for n in names))
    print("| figure | " + " | ".join(names) + " |")
    print("|---|" + "---|" * len(names))
    for label, key in keys:
        print(f"| {label:<{width}} | " + " | ".join(_fmt(s.get(key)) for _, s in rows) + " |")
    print()
    print("Paper, transport time: " + ", ".join(f"{k}: {v:.2f} s" for k, v in PAPER_TABLES.items()))
    return 0


def _cmd_crosscheck(args: argparse.Namespace) -> int:
    """Run the same SSP in our master, libcosim and Ecos; exit 1 on any failure."""
    from .crosscheck import crosscheck, format_table

    tools = [t for t in str(args.tools or "ours").split(",") if t.strip()]
    report = crosscheck(
        args.scenario,
        tools=tools,
        swaps=tuple(args.swap or ()),
        stop_time=args.stop_time,
        out_dir=args.out,
        interval=getattr(args, "interval", None),
    )
    print(format_table(report))
    print(f"results: {report.out_dir}")
    for f in report.failures:
        print(f"crane-cosim crosscheck: {f}", file=sys.stderr)
    return 0 if report.passed else 1


def _cmd_sweep(args: argparse.Namespace) -> int:
    """Run the runs of a sweep file on a local Dask cluster or a scheduler."""
    import importlib.util

    from .resources import find_shipped_file
    from .sweep import sweep_command

    if importlib.util.find_spec("distributed") is None:
        raise MasterError(
            "Python package 'distributed' not installed (pip install crane-cosim[sweep])"
        )
    return int(
        sweep_command(
            find_shipped_file(args.sweep_file, "sweeps"),
            Path(args.out) if args.out else None,
            scheduler=args.scheduler,
            workers=args.workers,
            keep_runs=bool(args.keep_runs),
        )
    )


def build_parser() -> argparse.ArgumentParser:
    """The argument parser of ``crane-cosim`` (all subcommands)."""
    p = argparse.ArgumentParser(
        prog="crane-cosim",
        description="FMI co-simulation of the autonomous overhead crane (Kawasaki et al. 2014).",
    )
    sub = p.add_subparsers(dest="command", required=True, metavar="COMMAND")

    b = _command(sub, "build", _cmd_build, "build the four FMUs")
    b.add_argument(
        "--out",
        metavar="DIR",
        help="output folder (default: fmus/build; installed: the user cache, see README)",
    )
    b.add_argument(
        "--fmi",
        choices=("2", "3"),
        default="2",
        help="FMI version: 2 (pythonfmu, default), 3 (pythonfmu3; default folder fmus/build/fmi3)",
    )

    v = _command(sub, "validate", _cmd_validate, "validate an FMU or an SSP system")
    v.add_argument("file", metavar="FILE", help="an .fmu, .ssp, .ssd or a folder with an SSD")
    v.add_argument(
        "--against",
        metavar="BLOCK",
        help="also check the FMU against a block contract (CranePlant, UltrasonicSensor, "
        "PathPlanner, AntiSwayController, or a contract .json); refusals count as problems",
    )

    r = _command(sub, "run", _cmd_run, "run a scenario (default: the paper's 2-DOF experiment)")
    _shared(r, "scenario")
    r.add_argument("--out", metavar="DIR", help="output folder (default: results/<scenario>)")
    r.add_argument("--algorithm", choices=ALGORITHMS, help="override")
    _shared(r, "--swap", "--stop-time", "--step")
    r.add_argument("--quiet", action="store_true", help="no progress bar")
    r.add_argument("--no-plots", action="store_true", help="skip the PNG figures")
    r.add_argument(
        "--on-error",
        choices=("stop", "continue"),
        default="stop",
        help="on fmi2Discard or a NaN/infinite output: stop (default) or log and go on",
    )
    r.add_argument(
        "--isolate",
        nargs="?",
        const="",
        metavar="INSTANCES",
        help="run FMUs in child processes (all, or a comma-separated list); put it "
        "after SCENARIO or use --isolate=a,b",
    )
    r.add_argument(
        "--step-timeout",
        type=float,
        metavar="S",
        help="wall-time limit of one FMU step [s] (isolates every component)",
    )
    r.add_argument(
        "--strict-order",
        action="store_true",
        help="Gauss-Seidel: refuse an algebraic loop instead of cutting it",
    )
    r.add_argument(
        "--settle-after",
        type=float,
        metavar="S",
        help=(
            "stop S seconds after the planner reports reached, stuck or too close, "
            "once the trolley rests (at most 10 s later; use >= 3 s: residual swing "
            "is measured from 2 s after arrival)"
        ),
    )
    r.add_argument(
        "--interval", type=float, metavar="S", help="recording interval of results.csv [s]"
    )
    r.add_argument(
        "--layout",
        metavar="FILE",
        help="layout file (TOML, docs/layouts.md): the true obstacles of sensor and planner, "
        "the planner's goal and the plant's start",
    )
    r.add_argument(
        "--limit",
        action="append",
        metavar="NAME=N",
        help="raise a resource bound: ticks (default 1e8), steps (4e8), result_bytes (4e9)",
    )
    r.add_argument("--no-limits", action="store_true", help="lift every resource bound")
    r.add_argument(
        "--real-time",
        nargs="?",
        const=1.0,
        type=float,
        metavar="FACTOR",
        help="pace the run to the wall clock, FACTOR times real time (default 1); late "
        "steps and the worst lateness go to summary.json",
    )
    r.add_argument(
        "--real-time-tolerance",
        type=float,
        default=0.1,
        metavar="S",
        help="largest lateness of a step [s] for which a paced run keeps up (default 0.1)",
    )

    e = _command(
        sub,
        "export",
        _cmd_export,
        "write a scenario as a self-contained .ssp archive (FMUs inside)",
    )
    e.add_argument("scenario", metavar="SCENARIO", help="an .ssp, .ssd, folder or shipped name")
    e.add_argument("out", metavar="OUT.ssp", help="the archive to write")
    _shared(e, "--stop-time", "--step")

    la = _command(
        sub, "layout", _cmd_layout, "check a layout file, or write one of a layout family"
    )
    lsub = la.add_subparsers(dest="layout_command", required=True, metavar="ACTION")
    lc = lsub.add_parser(
        "check",
        help="narrowest passage on the true map against load radius + planner margin",
        description="Exit 0: feasible; 2: mistakes in the file; 4: no route keeps the margin.",
    )
    lc.add_argument("file", metavar="FILE", help="a layout file (TOML)")
    lc.add_argument(
        "--margin",
        type=float,
        metavar="M",
        help="clearance needed beyond the load radius [m] (default: the planner's margin)",
    )
    lf = lsub.add_parser(
        "family",
        help="print the layout of a family and seed as a layout file",
        description="Print a layout of master.families as TOML (redirect it into a file).",
    )
    lf.add_argument("family", metavar="FAMILY", help="random, wall, block, low, pocket, ...")
    lf.add_argument("seed", type=int, metavar="SEED")

    c = _command(sub, "compare", _cmd_compare, "paper-style tables of several runs side by side")
    c.add_argument("dirs", nargs="+", metavar="DIR", help="output folders of 'run'")

    x = _command(
        sub,
        "crosscheck",
        _cmd_crosscheck,
        "run one SSP in several masters and compare the trajectories",
    )
    _shared(x, "scenario")
    x.add_argument(
        "--tools", default="ours,libcosim,ecos", help="comma-separated (default: %(default)s)"
    )
    _shared(x, "--swap", "--stop-time")
    x.add_argument("--out", metavar="DIR", help="folder for each tool's results")

    k = _command(
        sub,
        "conformance",
        _cmd_conformance,
        "run a replacement FMU alone against a block's reference trajectory",
    )
    k.add_argument(
        "block",
        metavar="BLOCK",
        help="CranePlant, UltrasonicSensor, PathPlanner or AntiSwayController",
    )
    k.add_argument("fmu", metavar="FMU", help="the candidate .fmu")

    w = _command(sub, "sweep", _cmd_sweep, "run a parameter sweep or Monte Carlo study on Dask")
    w.add_argument("sweep_file", metavar="SWEEP_FILE", help="a sweep file (TOML or JSON)")
    w.add_argument("--scheduler", metavar="ADDRESS", help="a running Dask scheduler")
    w.add_argument("--workers", type=int, metavar="N", help="local worker processes")
    w.add_argument("--out", metavar="DIR", help="output folder (default: results/<sweep>)")
    w.add_argument("--keep-runs", action="store_true", help="keep each run's folder")
    return p


#: Arguments that several subcommands share, each defined once (see :func:`_shared`).
_SHARED_ARGUMENTS: dict[str, dict[str, object]] = {
    "scenario": {"nargs": "?", "metavar": "SCENARIO", "help": "an .ssp, .ssd or folder"},
    "--swap": {
        "action": "append",
        "metavar": "INSTANCE=FILE.fmu",
        "help": "replace an instance's FMU",
    },
    "--stop-time": {"type": float, "metavar": "S", "help": "stop time [s]"},
    "--step": {"type": float, "metavar": "S", "help": "base step [s]"},
}


def _command(
    sub: argparse._SubParsersAction, name: str, func: Callable[[argparse.Namespace], int], help: str
) -> argparse.ArgumentParser:
    """Add the subcommand ``name``, which runs ``func(args)``; returns its parser.

    ``help`` is its line in ``crane-cosim --help``; its own ``--help`` describes it
    with the docstring of ``func``.
    """
    parser = sub.add_parser(name, help=help, description=inspect.getdoc(func))
    parser.set_defaults(func=func)
    return parser


def _shared(parser: argparse.ArgumentParser, *names: str) -> None:
    """Add the shared arguments ``names`` (keys of ``_SHARED_ARGUMENTS``) to ``parser``."""
    for name in names:
        parser.add_argument(name, **_SHARED_ARGUMENTS[name])  # type: ignore[arg-type]


#: errno values of an environment fault (exit code 1), not of bad input.
IO_FAULTS = frozenset(
    getattr(errno, n)
    for n in ("ENOSPC", "EDQUOT", "EROFS", "EACCES", "EPERM", "EIO")
    if hasattr(errno, n)
)


def main(argv: Sequence[str] | None = None) -> int:
    """Entry point of ``crane-cosim``; returns the exit code.

    Library warnings (numpy's, for example) are held back while the command
    runs: after an error they are dropped, so the error is the one line on
    stderr; after success each is shown once, as ``warning: ...``.
    """
    parser = build_parser()
    args = parser.parse_args(argv)
    held: list[str] = []

    def hold(message, category, filename, lineno, file=None, line=None) -> None:
        text = f"{category.__name__}: {plain_text(' '.join(str(message).split()))}"
        if text not in held and len(held) < 20:
            held.append(text)

    with warnings.catch_warnings():
        warnings.simplefilter("default")
        warnings.showwarning = hold
        code = _main(args)
    if code == EXIT_OK:
        for text in held:
            print(f"crane-cosim {args.command}: warning: {text}", file=sys.stderr)
    return code


def _main(args: argparse.Namespace) -> int:
    def error(text: object) -> None:
        line = plain_text(" ".join(str(text).split()))
        print(f"crane-cosim {args.command}: error: {line}", file=sys.stderr)

    try:
        return int(args.func(args))
    except OutputError as exc:
        error(exc)
        return EXIT_FAULT
    except MasterError as exc:
        error(exc)
        return EXIT_INPUT
    except OSError as exc:
        if exc.errno in IO_FAULTS:  # the environment's fault, not bad input
            where = f"{exc.filename}: " if exc.filename is not None else ""
            error(f"{where}I/O error: {exc.strerror or exc}")
            return EXIT_FAULT
        error(exc)
        return EXIT_INPUT
    except ValueError as exc:
        error(exc)
        return EXIT_INPUT
    except KeyboardInterrupt as exc:  # Ctrl-C, or RunInterrupted by SIGTERM / SIGHUP
        signum = getattr(exc, "signum", None)
        how = f" by {exc.signal}" if signum is not None else ""
        print(f"crane-cosim {args.command}: interrupted{how}", file=sys.stderr)
        return EXIT_INTERRUPTED if signum is None else 128 + signum


if __name__ == "__main__":
    sys.exit(main())
