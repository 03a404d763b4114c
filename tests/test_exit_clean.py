"""A process that ran pythonfmu FMUs through the master must exit cleanly.

pythonfmu 0.7.0's native library releases its global ``std::shared_ptr<PyState>``
twice when it is still loaded at process exit (a C++ static destructor, then its
``__attribute__((destructor))``), decrementing a counter inside the freed block.
The first pythonfmu library of a process always stays loaded (glibc will not
unload a library defining ``STB_GNU_UNIQUE`` symbols), so the corruption happens
at every exit and glibc aborts ("corrupted double-linked list", exit code 134)
in a fraction of the runs, after all results were written.
:class:`crane_cosim.master.engine.fmpy_slave.FmpySlave` releases that state right after
``fmi2Instantiate``.

Two checks, each in fresh subprocesses running the paper's four-FMU system:

* black box: several runs, every one exits with code 0 and nothing on stderr
  mentions a heap corruption or an abort (the abort itself is intermittent);
* white box, deterministic: in every pythonfmu library still mapped after the
  run, the 16 bytes of the global ``pyState`` (read through the library's own
  ELF symbol table) are zero, so neither exit-time release can touch freed
  memory. This check fails on every run without the fix.
"""

from __future__ import annotations

import os
import sys
import textwrap

import pytest

from tests.helpers import SCENARIO, run_script, script_report

RUNS = 5

pytestmark = pytest.mark.skipif(not sys.platform.startswith("linux"), reason="glibc / ELF only")

DRIVER = textwrap.dedent(
    r'''
    import ctypes, json, struct, sys, zipfile
    from pathlib import Path

    from crane_cosim.app.run import run_scenario
    from crane_cosim.master.run import RunOptions

    scenario, out, build = Path(sys.argv[1]), Path(sys.argv[2]), Path(sys.argv[3])
    rep = run_scenario(
        scenario, RunOptions(out_dir=out, stop_time=0.2, plots=False, progress=False)
    )

    def symbol_value(elf: bytes, wanted: bytes):
        """st_value of a symbol in the .symtab of an ELF64 little-endian object."""
        shoff = struct.unpack_from("<Q", elf, 0x28)[0]
        shentsize, shnum = struct.unpack_from("<HH", elf, 0x3A)
        sections = [struct.unpack_from("<IIQQQQIIQQ", elf, shoff + i * shentsize)
                    for i in range(shnum)]
        for sh in sections:
            if sh[1] != 2:  # SHT_SYMTAB
                continue
            strtab = sections[sh[6]][4]
            for j in range(sh[5] // sh[9]):
                name, _, _, _, value, _ = struct.unpack_from("<IBBHQQ", elf, sh[4] + j * sh[9])
                start = strtab + name
                if elf[start:elf.index(b"\0", start)] == wanted:
                    return value
        return None

    states = {}
    bases = {}
    for line in Path("/proc/self/maps").read_text().splitlines():
        fields = line.replace(" (deleted)", "").split()
        if len(fields) == 6 and "/binaries/linux64/" in fields[5] and fields[2] == "00000000":
            bases.setdefault(fields[5], int(fields[0].split("-")[0], 16))
    for path, base in bases.items():
        model = Path(path).stem
        with zipfile.ZipFile(build / f"{model}.fmu") as z:
            elf = z.read(f"binaries/linux64/{model}.so")
        value = symbol_value(elf, b"_ZN12_GLOBAL__N_17pyStateE")
        if value is not None:  # a pythonfmu library with the global PyState
            states[model] = ctypes.string_at(base + value, 16).hex()
    print(json.dumps({"ended": rep.summary["ended"], "py_states": states}))
    '''
)


def test_runs_exit_cleanly_and_pythonfmu_state_is_released(built_fmus, tmp_path):
    checked = 0
    for i in range(RUNS):
        proc = run_script(tmp_path, DRIVER, SCENARIO, tmp_path / f"run{i}", built_fmus)
        err = proc.stderr.lower()
        assert proc.returncode == 0, f"run {i}: exit code {proc.returncode}\n{proc.stderr[-2000:]}"
        for word in ("corrupted", "aborted", "double free", "segmentation fault"):
            assert word not in err, f"run {i}: {word!r} on stderr\n{proc.stderr[-2000:]}"
        report = script_report(proc)
        assert report["ended"] == "completed"
        # a library still mapped at exit must hold no PyState for its destructors
        for model, raw in report["py_states"].items():
            assert raw == "00" * 16, f"run {i}: {model} still holds its PyState ({raw})"
            checked += 1
    assert checked >= RUNS, "no pythonfmu library left mapped: the white-box check did not run"


LOG_DRIVER = textwrap.dedent(
    r"""
    import gc, json, sys
    from pathlib import Path

    from crane_cosim.master.engine.fmpy_slave import FmpySlave
    from crane_cosim.master.errors import FmuError

    build = Path(sys.argv[1])
    a = FmpySlave(build / "CranePlant.fmu", "a")
    b = FmpySlave(build / "PathPlanner.fmu", "b")  # instantiated last

    def provoke():  # a step before initialisation: CraneSlave logs why it discards
        try:
            a.do_step(0.0, 0.1)
        except FmuError as exc:
            return str(exc)

    first = provoke()
    logs = {"a": a.get_log(), "b": b.get_log()}
    b.free()
    del b
    gc.collect()  # b's Python objects are gone; a logs again
    second = provoke()
    a.free()
    print(json.dumps({"first": first, "second": second, "logs": logs, "a_after": a.get_log()}))
    """
)


def test_log_messages_reach_their_own_slave_after_others_are_gone(built_fmus, tmp_path):
    # before the fix: b received a's messages, then a's next message called b's
    # garbage-collected ctypes callback (SIGSEGV, exit code -11)
    report = script_report(run_script(tmp_path, LOG_DRIVER, built_fmus))
    assert report["logs"]["b"] == []
    assert len(report["logs"]["a"]) == 1 and "not initialised" in report["logs"]["a"][0]
    assert "not initialised" in report["first"] and "not initialised" in report["second"]
    assert len(report["a_after"]) == 2


FAIL_DRIVER = r"""
import json, sys
from crane_cosim.master.engine import Execution, FmpySlave, MockSlave
from crane_cosim.master.errors import FmuError
from crane_cosim.master.system import Connection

report = {}
for fault in (1, 9, 9):
    src = MockSlave("src", outputs={"y": 0.0}, output=lambda t, s, u, p: {"y": t})
    f = FmpySlave(sys.argv[1], "f")
    ex = Execution([src, f], [Connection("src", "y", "f", "u")], stop_time=0.5,
                   base_step=0.1, parameters={"f": {"fault": fault, "fault_time": 0.2}})
    try:
        with ex:
            ex.run()
    except FmuError as exc:
        report[fault] = [exc.status, exc.log, f.unzip_directory]
print(json.dumps(report))
"""


def test_fatal_fmu_is_not_freed_twice_and_percent_survives(fault_fmu, tmp_path):
    # the debug allocator poisons freed Python memory: a second release of
    # pythonfmu's objects in fmi2FreeInstance after fmi2Fatal crashes at once
    env = {**os.environ, "PYTHONMALLOC": "debug"}
    report = script_report(run_script(tmp_path, FAIL_DRIVER, fault_fmu, env=env))
    status, log, unzip = report["1"]
    assert status == "fmi2Discard"
    # the text as logged, not used as a format (tests/fault_fmus/crane_errtest_fault.py)
    assert "fault 1 at t=0.2: 100% injected, %s %d stay as written" in log
    status, log, unzip = report["9"]  # an exception: fmi2Fatal, pythonfmu cites its text
    assert status == "fmi2Fatal" and "injected exception at t=0.2" in log
    assert unzip is None  # the temporary folder is removed even though the FMU is not freed
