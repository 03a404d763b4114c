"""Transport figures of a crane run, computed from its recorded signals.

The figures are those of ``summary.json`` (issue 4): arrival, transport time,
peak and residual swing, final error, clearance and collisions. They are
computed from the results alone (plus the obstacle layout and goal that the
SSP gives the sensor and the planner), so that the same code rates a run of
our master, of libcosim or of Ecos.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass

import numpy as np

from crane_cosim.crane_components.geometry import Box, cylinder_box_clearance
from crane_cosim.crane_components.planner import REASON_TEXT
from crane_cosim.master.generic_report import read_results_csv

from .outcome import held_to_end, outcome_figures

__all__ = [
    "CRANE_SIGNALS",
    "PLANNER_REASONS",
    "Collision",
    "TransportLayout",
    "is_crane_system",
    "layout_from_parameters",
    "planner_reason",
    "read_results_csv",
    "transport_summary",
]

MAX_OBSTACLES = 32  # the FMUs' obstacle slots (fmus/_sensing.py N_SLOTS)
#: The planner FMU's Integer ``reason_code`` -> text (crane_components.planner.REASON_TEXT).
PLANNER_REASONS: dict[int, str] = dict(REASON_TEXT)


def planner_reason(code: float | int | None) -> str | None:
    """Text of a planner ``reason_code`` (None for None; unknown codes are named)."""
    if code is None or (isinstance(code, float) and not math.isfinite(code)):
        return None
    c = int(code)
    return PLANNER_REASONS.get(c, f"unknown reason code {c}")


@dataclass(frozen=True)
class TransportLayout:
    """What a transport is rated against.

    Parameters
    ----------
    goal : tuple of float
        Goal position of the load (bottom-face centre) [m].
    boxes : tuple of Box
        The true obstacles.
    load_radius, load_height : float
        Load column geometry [m].
    goal_tol : float
        Distance to the goal under which the load has arrived [m].
    workspace : tuple of float
        Extent ``(x_size, y_size, z_size)`` of the workspace ``[0, x_size] x
        [0, y_size] x [0, z_size]`` the load column must stay in [m].
    """

    goal: tuple[float, float, float]
    boxes: tuple[Box, ...]
    load_radius: float = 0.05
    load_height: float = 0.03
    goal_tol: float = 0.005
    workspace: tuple[float, float, float] = (1.2, 0.75, 0.35)


@dataclass(frozen=True)
class Collision:
    """A contiguous interval in which the load overlapped an obstacle."""

    start_s: float
    end_s: float
    x: float
    y: float
    z: float
    depth_mm: float


def layout_from_parameters(
    sensor: Mapping[str, object], planner: Mapping[str, object], plant: Mapping[str, object]
) -> TransportLayout:
    """Build the layout from the parameter bindings of the sensor, planner and plant.

    The boxes are the union of the sensor's and the planner's obstacle slots.

    Parameters
    ----------
    sensor, planner, plant : mapping
        ``{variable: value}`` start values of each instance (SSP bindings).
        Missing entries take the FMUs' defaults (paper goal, load geometry).
    """
    # The true obstacles: the slots of the sensor and of the planner together. A run
    # that blinds the sensor (its slots emptied) must still be rated against them.
    boxes: list[Box] = []
    for src in (sensor, planner):
        count = int(src.get("obstacle_count", 0))
        for i in range(1, min(count, MAX_OBSTACLES) + 1):
            p = f"obstacle[{i}]."
            b = Box(
                float(src[p + "x_min"]),
                float(src[p + "x_max"]),
                float(src[p + "y_min"]),
                float(src[p + "y_max"]),
                float(src[p + "height"]),
            )
            if b not in boxes:
                boxes.append(b)
    goal = (
        float(planner.get("x_g", 1.05)),
        float(planner.get("y_g", 0.65)),
        float(planner.get("z_g", 0.32)),
    )
    return TransportLayout(
        goal=goal,
        boxes=tuple(boxes),
        load_radius=float(plant.get("load_radius", 0.05)),
        load_height=float(plant.get("load_height", 0.03)),
        goal_tol=float(planner.get("goal_tol", 0.005)),
        workspace=_workspace_of(sensor, planner),
    )


def _workspace_of(
    sensor: Mapping[str, object], planner: Mapping[str, object]
) -> tuple[float, float, float]:
    """Workspace extent [m] bound on the planner (else the sensor; else the paper's)."""
    default = (1.2, 0.75, 0.35)
    return tuple(  # type: ignore[return-value]
        float(planner.get(n, sensor.get(n, d)))
        for n, d in zip(("x_size", "y_size", "z_size"), default, strict=True)
    )


#: Recorded signals by which the crane application recognises a crane system.
CRANE_SIGNALS = ("plant.x_load", "plant.y_load", "plant.z_load")


def is_crane_system(columns: Mapping[str, object] | list[str]) -> bool:
    """True if the recorded signals are those of a crane (:data:`CRANE_SIGNALS`).

    Only then are the transport figures, the planner status and the crane
    figures computed; any other system gets the generic summary alone
    (:mod:`crane_cosim.master.generic_report`).
    """
    return all(name in columns for name in CRANE_SIGNALS)


def _clearance(x: np.ndarray, y: np.ndarray, z: np.ndarray, layout: TransportLayout) -> np.ndarray:
    """Smallest load-to-obstacle gap at each sample [m] (inf without obstacles)."""
    gap = np.full(x.shape, math.inf)
    for box in layout.boxes:
        for k in range(x.size):
            c = cylinder_box_clearance(
                np.array([x[k], y[k], z[k]]), layout.load_radius, layout.load_height, box
            )
            if c < gap[k]:
                gap[k] = c
    return gap


def transport_summary(
    cols: Mapping[str, np.ndarray],
    layout: TransportLayout,
    plant: str = "plant",
    planner: str | None = "planner",
    residual_window_s: float = 2.0,
) -> dict[str, object]:
    """Transport figures of one run.

    Parameters
    ----------
    cols : mapping
        Recorded signals: ``time`` and ``<instance>.<variable>`` columns.
    layout : TransportLayout
        Goal and obstacles.
    plant, planner : str
        Instance names of the plant and the planner (planner may be None).
    residual_window_s : float
        Residual swing is the largest swing from this long after arrival on [s];
        with less recorded time after arrival, from arrival on.

    Returns
    -------
    dict
        ``reached_goal``, ``transport_time_s`` (from when the load's rest position,
        the suspension point ``(x_t, y_t)`` at the load height, stays within the goal
        tolerance and the planner reports reached), ``max_swing_deg`` (and per
        axis), ``residual_swing_deg`` (and per axis), ``final_error_mm`` (the load
        itself, swing included), ``final_rest_error_mm`` (its rest position),
        ``min_clearance_mm``, ``collisions`` (count) and ``collision_events``
        (start and end time [s], deepest point ``x, y, z`` [m], depth [mm]); when
        the planner's ``reason_code`` (and ``sensor_faults``) were recorded, also
        ``planner_reason_code``, ``planner_reason`` (its text, the last recorded
        value: why the planner stopped) and ``sensor_faults`` (bitmask). Issue 13
        (:func:`crane_cosim.app.outcome.outcome_figures`): ``success``, ``outcome``,
        ``outcome_reason``, ``reached_goal_strict``, ``transport_time_strict_s``,
        ``load_settled_time_s``, ``max_rope_angle_deg``, ``residual_rope_angle_deg``,
        ``bound_violations``, ``bound_violation_max_depth_m`` and
        ``bound_violation_events``; ``reached_goal`` and ``transport_time_s`` keep
        the latched rule above.
    """
    t = np.asarray(cols["time"], dtype=float)
    xl, yl, zl = (np.asarray(cols[f"{plant}.{v}"]) for v in ("x_load", "y_load", "z_load"))
    alpha = np.asarray(cols[f"{plant}.alpha"])
    beta = np.asarray(cols[f"{plant}.beta"])
    g = np.asarray(layout.goal)
    err = np.sqrt((xl - g[0]) ** 2 + (yl - g[1]) ** 2 + (zl - g[2]) ** 2)
    # Arrival is judged on the load's rest position, below the suspension point: the
    # swinging load itself passes the goal twice per period (0.5 deg of swing on a
    # 0.33 m rope is 2.9 mm) and an undamped swing never stays within the tolerance.
    # The swing left at arrival is rated separately (residual swing).
    xs, ys = (cols.get(f"{plant}.{v}") for v in ("x_t", "y_t"))
    if xs is not None and ys is not None:
        xs, ys = np.asarray(xs), np.asarray(ys)
        rest_err = np.sqrt((xs - g[0]) ** 2 + (ys - g[1]) ** 2 + (zl - g[2]) ** 2)
    else:
        rest_err = err
    inside = rest_err <= layout.goal_tol
    status_col = f"{planner}.status" if planner else None
    if status_col and status_col in cols:
        inside = inside & (np.asarray(cols[status_col]) == 1)
    # arrival: first sample from which the load stays within the goal tolerance
    arrived_idx = held_to_end(inside)
    reached = arrived_idx is not None
    swing = np.degrees(np.maximum(np.abs(alpha), np.abs(beta)))
    if reached:
        t_arr = float(t[arrived_idx])
        t_from = t_arr + residual_window_s if t[-1] >= t_arr + residual_window_s else t_arr
        after = t >= t_from
        res_x = float(np.degrees(np.max(np.abs(alpha[after])))) if after.any() else math.nan
        res_y = float(np.degrees(np.max(np.abs(beta[after])))) if after.any() else math.nan
    else:
        t_arr = math.nan
        res_x = res_y = math.nan
    gap = _clearance(xl, yl, zl, layout)
    events: list[Collision] = []
    hit = gap < 0.0
    k = 0
    while k < hit.size:
        if hit[k]:
            j = k
            while j + 1 < hit.size and hit[j + 1]:
                j += 1
            deepest = k + int(np.argmin(gap[k : j + 1]))
            events.append(
                Collision(
                    float(t[k]),
                    float(t[j]),
                    float(xl[deepest]),
                    float(yl[deepest]),
                    float(zl[deepest]),
                    float(-gap[deepest] * 1e3),
                )
            )
            k = j + 1
        else:
            k += 1
    min_gap = float(np.min(gap)) if gap.size else math.inf
    extra: dict[str, object] = {}
    if planner and f"{planner}.reason_code" in cols and len(cols[f"{planner}.reason_code"]):
        code = int(np.asarray(cols[f"{planner}.reason_code"])[-1])
        extra["planner_reason_code"] = code
        extra["planner_reason"] = planner_reason(code)
    if planner and f"{planner}.sensor_faults" in cols and len(cols[f"{planner}.sensor_faults"]):
        extra["sensor_faults"] = int(np.max(np.asarray(cols[f"{planner}.sensor_faults"])))
    honest = outcome_figures(
        cols,  # type: ignore[arg-type]
        plant=plant,
        planner=planner,
        goal=layout.goal,
        goal_tol=layout.goal_tol,
        load_radius=layout.load_radius,
        load_height=layout.load_height,
        workspace=layout.workspace,
        latched_s=t_arr,
        residual_from_s=t_from if reached else math.nan,
        collisions=[e.__dict__ for e in events],
    )
    return {
        "reached_goal": bool(reached),
        # issue 13: success (strict arrival, no collision, no bound violation) beside it
        **{k: honest.pop(k) for k in ("success", "outcome", "outcome_reason")},
        "reached_goal_strict": honest.pop("reached_goal_strict"),
        "transport_time_s": t_arr,
        "transport_time_strict_s": honest.pop("transport_time_strict_s"),
        "max_swing_deg": float(np.max(swing)) if swing.size else math.nan,
        "max_swing_x_deg": float(np.degrees(np.max(np.abs(alpha)))) if alpha.size else math.nan,
        "max_swing_y_deg": float(np.degrees(np.max(np.abs(beta)))) if beta.size else math.nan,
        "residual_swing_deg": max(res_x, res_y) if reached else math.nan,
        "residual_swing_x_deg": res_x,
        "residual_swing_y_deg": res_y,
        "final_error_mm": float(err[-1] * 1e3) if err.size else math.nan,
        "final_rest_error_mm": float(rest_err[-1] * 1e3) if rest_err.size else math.nan,
        "min_clearance_mm": min_gap * 1e3 if math.isfinite(min_gap) else None,
        "collisions": len(events),
        "collision_events": [e.__dict__ for e in events],
        **honest,  # load_settled_time_s, rope angle, workspace-bound violations
        **extra,
    }
