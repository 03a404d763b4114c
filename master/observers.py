"""Observers of an execution (the engine's :mod:`crane_cosim.master.engine.observers`, re-exported).

The observer interface (:class:`Observer`, a Protocol) and the observers that
ship with the master live in the engine package, so that the engine imports
nothing above it; this module keeps the short import path.
"""

from __future__ import annotations

from crane_cosim.master.engine.observers import (
    CallbackObserver,
    CsvObserver,
    LastValueObserver,
    Observer,
)

__all__ = ["CallbackObserver", "CsvObserver", "LastValueObserver", "Observer"]
