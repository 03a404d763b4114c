"""The one progress bar (master.progress): on a terminal only, the same for run and sweep."""

from __future__ import annotations

import io

import pytest
from crane_cosim.master import progress


class _Tty(io.StringIO):
    def isatty(self) -> bool:
        return True


def _draw(monkeypatch: pytest.MonkeyPatch, make, tty: bool = True) -> str:
    err = _Tty() if tty else io.StringIO()
    monkeypatch.setattr(progress.sys, "stderr", err)
    make()
    return err.getvalue()


def test_run_bar_counts_simulated_seconds_on_a_terminal(monkeypatch: pytest.MonkeyPatch) -> None:
    from crane_cosim.master.run import _Progress

    def make() -> None:
        p = _Progress(0.0, 4.0, True)
        p.bar.delay = 0  # the 1 s grace is wall time; not waited for here
        for t in (1.0, 2.0, 4.0, 4.5):  # past the stop time: clamped
            p.update(t)
        p.close()

    out = _draw(monkeypatch, make)
    assert "run: 100%" in out and "4.0/4.0" in out and " s/s" in out


def test_sweep_bar_counts_runs_and_statuses(monkeypatch: pytest.MonkeyPatch) -> None:
    from crane_cosim.app.sweep import _Bar

    def make() -> None:
        b = _Bar(3, 1, True)  # one run resumed from the journal
        b.bar.delay = 0
        b.add("ok")
        b.add("failed")
        b.close()

    out = _draw(monkeypatch, make)
    assert "sweep: 100%" in out and "3/3" in out and "runs" in out
    assert "ok 1  failed 1  timeout 0" in out


@pytest.mark.parametrize(("tty", "enabled"), [(False, True), (True, False)])
def test_no_bar_off_a_terminal_or_when_quiet(
    monkeypatch: pytest.MonkeyPatch, tty: bool, enabled: bool
) -> None:
    def make() -> None:
        bar = progress.progress_bar(10, unit=" runs", enabled=enabled, delay=0)
        bar.update(10)
        bar.close()

    assert _draw(monkeypatch, make, tty=tty) == ""
