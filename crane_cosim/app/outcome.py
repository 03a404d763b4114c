"""The honest outcome of a crane transport (issue 13): success, strict arrival, bounds.

Computed from the recorded signals alone, like the rest of ``summary.json``
(:mod:`crane_cosim.app.summary`):

- **strict arrival**: the first sample from which the load's rest position (the
  suspension point ``(x_t, y_t)`` at the load height) stays within the goal
  tolerance *and* the trolley's speed ``hypot(vx_t, vy_t)`` stays below
  :data:`REST_SPEED` (1 mm/s), up to the end of the record;
- **rope angle** from vertical ``acos(cos(alpha) cos(beta))``, the swing the
  per-axis angles understate when both axes swing;
- **workspace-bound violations**: each contiguous interval in which the load's
  column (radius and height, not its centre) pokes out of the workspace
  through one of its six faces, with its deepest point;
- the **outcome** (:data:`OUTCOMES`) and its reason, and ``success`` = arrived
  (strictly) AND no collision AND no bound violation.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from crane_cosim.master.errors import MasterError

__all__ = [
    "BOUND_TOL",
    "MERGE_S",
    "OUTCOMES",
    "REST_SPEED",
    "REST_WAIT_S",
    "BoundViolation",
    "bound_violations",
    "held_to_end",
    "rope_angle",
    "settled",
    "transport_outcome",
]

#: Trolley speed below which the trolley is at rest [m/s] (strict arrival).
REST_SPEED = 1e-3
#: Longest wait for the trolley to rest past the settle time [s] (:func:`settled`).
REST_WAIT_S = 10.0
#: Depth up to which a bound crossing is not a violation [m]: 1 um, far below
#: anything physical, above rounding (the load rests on the floor at z = 1e-17 m,
#: a start on a wall touches it, a goal on the top face is held there to within
#: the swing's micrometre coupling into the load height).
BOUND_TOL = 1e-6
#: Crossings of one face closer in time than this are one violation [s] (a load
#: swinging across a wall crosses it once per swing period, 1.2 s on 0.33 m).
MERGE_S = 2.0
#: The outcomes of a completed run, best first after "reached".
OUTCOMES = ("reached", "stuck", "time limit", "collision", "out of bounds")

_SIDES = ("x_min", "x_max", "y_min", "y_max", "z_min", "z_max")
_SIDE_TEXT = {
    "x_min": "load edge {d} beyond the x = 0 side",
    "x_max": "load edge {d} beyond the x = {s:g} m side",
    "y_min": "load edge {d} beyond the y = 0 side",
    "y_max": "load edge {d} beyond the y = {s:g} m side",
    "z_min": "load bottom {d} below the floor",
    "z_max": "load top {d} above the workspace top (z = {s:g} m)",
}


@dataclass(frozen=True)
class BoundViolation:
    """A contiguous interval in which the load column left the workspace through one face.

    Attributes
    ----------
    side : str
        The face crossed: ``x_min``, ``x_max``, ``y_min``, ``y_max``, ``z_min``
        (the floor) or ``z_max`` (the top).
    start_s, end_s : float
        First and last sample of the interval [s].
    depth_m : float
        Largest distance of the load's extent beyond that face [m].
    x, y, z : float
        Load position (bottom-face centre) at the deepest sample [m].
    """

    side: str
    start_s: float
    end_s: float
    depth_m: float
    x: float
    y: float
    z: float


def held_to_end(ok: np.ndarray) -> int | None:
    """Index of the first sample from which ``ok`` holds to the end (None: never).

    Parameters
    ----------
    ok : ndarray of bool, shape (n,)
    """
    ok = np.asarray(ok, dtype=bool)
    if not ok.size or not ok[-1]:
        return None
    bad = np.flatnonzero(~ok)
    return int(bad[-1] + 1) if bad.size else 0


def rope_angle(alpha: np.ndarray, beta: np.ndarray) -> np.ndarray:
    """Angle of the rope from vertical, ``acos(cos(alpha) cos(beta))`` [rad].

    The plant hangs the load at ``(x_t - L sin(a) cos(b), y_t - L sin(b),
    H - L cos(a) cos(b))``, so the rope's unit vector is ``(sin a cos b, sin b,
    cos a cos b)``; its angle is computed with ``atan2`` (exact for small angles,
    where ``acos`` of a number near 1 loses digits).

    Parameters
    ----------
    alpha, beta : ndarray
        Swing angles about the two axes [rad].
    """
    a = np.asarray(alpha, dtype=float)
    b = np.asarray(beta, dtype=float)
    cb = np.cos(b)
    return np.arctan2(np.hypot(np.sin(a) * cb, np.sin(b)), np.cos(a) * cb)


def settled(ex: object, due: float, plant: str = "plant") -> bool:
    """The settle rule of ``settle_after_s`` (``crane-cosim run --settle-after``).

    True once ``due`` [s] is past and the trolley rests:
    ``hypot(<plant>.vx_t, <plant>.vy_t)`` below :data:`REST_SPEED`, the strict
    arrival's rule, so a run that stops there is judged on a record that ends at
    rest. Without those outputs, or :data:`REST_WAIT_S` after ``due``, the time
    alone decides.

    Parameters
    ----------
    ex : Execution
        The running co-simulation (its ``time`` [s] and ``get(instance, variable)``).
    due : float
        The planner's first verdict plus ``settle_after_s`` [s].
    plant : str
        Instance name of the plant.
    """
    t = float(ex.time)  # type: ignore[attr-defined]
    if t < due:
        return False
    if t >= due + REST_WAIT_S:
        return True
    try:
        vx = float(ex.get(plant, "vx_t"))  # type: ignore[attr-defined]
        vy = float(ex.get(plant, "vy_t"))  # type: ignore[attr-defined]
    except (KeyError, ValueError, MasterError):  # no such instance or variable
        return True
    return math.hypot(vx, vy) < REST_SPEED


def _intervals(mask: np.ndarray) -> list[tuple[int, int]]:
    """``(first, last)`` index of every run of True in ``mask``."""
    m = np.concatenate(([False], np.asarray(mask, dtype=bool), [False]))
    d = np.flatnonzero(np.diff(m.astype(np.int8)))
    return [(int(d[i]), int(d[i + 1]) - 1) for i in range(0, d.size, 2)]


def _merged(t: np.ndarray, runs: list[tuple[int, int]], gap_s: float) -> list[tuple[int, int]]:
    """``runs`` with those less than ``gap_s`` apart in time joined."""
    out: list[tuple[int, int]] = []
    for k, j in runs:
        if out and t[k] - t[out[-1][1]] < gap_s:
            out[-1] = (out[-1][0], j)
        else:
            out.append((k, j))
    return out


def bound_violations(
    t: np.ndarray,
    x: np.ndarray,
    y: np.ndarray,
    z: np.ndarray,
    load_radius: float,
    load_height: float,
    workspace: tuple[float, float, float],
    tol: float = BOUND_TOL,
    merge_s: float = MERGE_S,
) -> list[BoundViolation]:
    """Every interval in which the load column leaves the workspace, per face.

    Parameters
    ----------
    t : ndarray, shape (n,)
        Sample times [s].
    x, y, z : ndarray, shape (n,)
        Load position, the centre of its bottom face [m].
    load_radius, load_height : float
        The load column [m].
    workspace : tuple of 3 float
        ``(x_size, y_size, z_size)`` of ``[0, x_size] x [0, y_size] x [0, z_size]`` [m].
    tol : float
        Depths up to this are not violations [m] (default :data:`BOUND_TOL`).
    merge_s : float
        Crossings of the same face less than this apart (from the end of one to
        the start of the next) are one violation [s] (default :data:`MERGE_S`).

    Returns
    -------
    list of BoundViolation
        In the order of the faces (:data:`_SIDES`), then of time.
    """
    t, x, y, z = (np.asarray(v, dtype=float) for v in (t, x, y, z))
    r, h = float(load_radius), float(load_height)
    X, Y, Z = (float(v) for v in workspace)
    depth = {
        "x_min": r - x,
        "x_max": x + r - X,
        "y_min": r - y,
        "y_max": y + r - Y,
        "z_min": -z,
        "z_max": z + h - Z,
    }
    out: list[BoundViolation] = []
    for side in _SIDES:
        d = depth[side]
        for k, j in _merged(t, _intervals(d > tol), merge_s):
            m = k + int(np.argmax(d[k : j + 1]))
            out.append(
                BoundViolation(
                    side,
                    float(t[k]),
                    float(t[j]),
                    float(d[m]),
                    float(x[m]),
                    float(y[m]),
                    float(z[m]),
                )
            )
    return out


def _violation_text(v: BoundViolation, workspace: tuple[float, float, float]) -> str:
    size = {"x": workspace[0], "y": workspace[1], "z": workspace[2]}[v.side[0]]
    what = _SIDE_TEXT[v.side].format(d=f"{v.depth_m * 1e3:.1f} mm", s=size)
    return f"{what} (from t = {v.start_s:.2f} s)"


def transport_outcome(
    *,
    arrived_s: float,
    latched_s: float,
    end_s: float,
    collisions: list[dict[str, float]],
    violations: list[BoundViolation],
    workspace: tuple[float, float, float],
    planner_status: int | None = None,
    planner_reason_code: int | None = None,
    planner_reason: str | None = None,
) -> tuple[str, str]:
    """The outcome of a completed run (one of :data:`OUTCOMES`) and why.

    A collision outranks a bound violation, which outranks the arrival: a run
    that touched an obstacle is a "collision" even if the load arrived.

    Parameters
    ----------
    arrived_s : float
        Strict arrival time [s] (NaN: no strict arrival).
    latched_s : float
        Arrival time by the latched rule of ``transport_time_s`` [s] (NaN: none).
    end_s : float
        Time of the last sample [s].
    collisions : list of dict
        ``collision_events`` of the summary (``start_s``, ``depth_mm``, ...).
    violations : list of BoundViolation
    workspace : tuple of 3 float
        Workspace extent [m] (for the text).
    planner_status, planner_reason_code : int, optional
        The planner's last ``status`` (2 stuck, 3 too close) and ``reason_code``.
    planner_reason : str, optional
        Text of that reason code.

    Returns
    -------
    tuple of str
        ``(outcome, reason)``; the reason is one line.
    """
    also: list[str] = []
    if collisions:
        deepest = max(collisions, key=lambda c: c["depth_mm"])
        n = len(collisions)
        reason = (
            f"{n} collision{'s' if n > 1 else ''} with an obstacle, deepest "
            f"{deepest['depth_mm']:.1f} mm (from t = {deepest['start_s']:.2f} s)"
        )
        if violations:
            also.append(f"{len(violations)} workspace-bound violation(s)")
        outcome = "collision"
    elif violations:
        deepest_v = max(violations, key=lambda v: v.depth_m)
        n = len(violations)
        reason = f"{n} workspace-bound violation{'s' if n > 1 else ''}, deepest: " + (
            _violation_text(deepest_v, workspace)
        )
        outcome = "out of bounds"
    elif math.isfinite(arrived_s):
        return "reached", f"at rest within the goal tolerance from t = {arrived_s:.2f} s"
    else:
        outcome, reason = _not_arrived(
            latched_s, end_s, planner_status, planner_reason_code, planner_reason
        )
        return outcome, reason
    if math.isfinite(arrived_s):
        also.append(f"the load arrived at t = {arrived_s:.2f} s")
    else:
        also.append(
            _not_arrived(latched_s, end_s, planner_status, planner_reason_code, planner_reason)[1]
        )
    return outcome, reason + "; " + "; ".join(also)


def _not_arrived(
    latched_s: float,
    end_s: float,
    status: int | None,
    code: int | None,
    text: str | None,
) -> tuple[str, str]:
    """Outcome and reason of a run whose load did not (strictly) arrive."""
    if code == 13:  # the planner's own time_limit
        return "time limit", text or "the planner's time_limit was exceeded"
    if status in (2, 3):
        why = text or f"planner status {status}"
        return "stuck", why.split(": ", 1)[1] if why.startswith("stuck: ") else why
    if math.isfinite(latched_s):
        return "time limit", (
            f"the load reached the goal at t = {latched_s:.2f} s but was not at rest "
            f"by the end of the run (t = {end_s:.2f} s)"
        )
    return "time limit", f"the goal was not reached by the end of the run (t = {end_s:.2f} s)"


def outcome_figures(
    cols: dict[str, np.ndarray],
    *,
    plant: str,
    planner: str | None,
    goal: tuple[float, float, float],
    goal_tol: float,
    load_radius: float,
    load_height: float,
    workspace: tuple[float, float, float],
    latched_s: float,
    residual_from_s: float,
    collisions: list[dict[str, float]],
) -> dict[str, object]:
    """The figures of issue 13 for ``summary.json`` (see :func:`transport_outcome`).

    Parameters
    ----------
    cols : mapping
        Recorded signals (``time``, ``<plant>.x_t``, ...).
    plant, planner : str
        Instance names (planner may be None).
    goal, goal_tol, load_radius, load_height, workspace
        As in :class:`crane_cosim.app.summary.TransportLayout` [m].
    latched_s : float
        ``transport_time_s`` of the latched rule [s] (NaN: none).
    residual_from_s : float
        Start of the residual-swing window [s] (NaN: no arrival).
    collisions : list of dict
        ``collision_events`` of the summary.

    Returns
    -------
    dict
        ``success``, ``outcome``, ``outcome_reason``, ``reached_goal_strict``,
        ``transport_time_strict_s``, ``load_settled_time_s``,
        ``max_rope_angle_deg``, ``residual_rope_angle_deg``, ``bound_violations``
        (count), ``bound_violation_max_depth_m`` and ``bound_violation_events``.
    """
    t = np.asarray(cols["time"], dtype=float)
    xl, yl, zl = (
        np.asarray(cols[f"{plant}.{v}"], dtype=float) for v in ("x_load", "y_load", "z_load")
    )
    g = np.asarray(goal, dtype=float)
    xs = np.asarray(cols.get(f"{plant}.x_t", xl), dtype=float)
    ys = np.asarray(cols.get(f"{plant}.y_t", yl), dtype=float)
    rest_err = np.sqrt((xs - g[0]) ** 2 + (ys - g[1]) ** 2 + (zl - g[2]) ** 2)
    near = rest_err <= goal_tol
    vx, vy = cols.get(f"{plant}.vx_t"), cols.get(f"{plant}.vy_t")
    if vx is not None and vy is not None:
        speed = np.hypot(np.asarray(vx, dtype=float), np.asarray(vy, dtype=float))
    else:  # no trolley speed recorded: differentiate the trolley position
        speed = _speed(t, xs, ys)
    k = held_to_end(near & (speed < REST_SPEED))
    arrived = float(t[k]) if k is not None else math.nan
    k_load = held_to_end(near & (_speed(t, xl, yl) < REST_SPEED))
    theta = np.degrees(rope_angle(cols[f"{plant}.alpha"], cols[f"{plant}.beta"]))
    after = t >= residual_from_s if math.isfinite(residual_from_s) else np.zeros(t.shape, bool)
    viol = bound_violations(t, xl, yl, zl, load_radius, load_height, workspace)
    status = code = text = None
    if planner and f"{planner}.status" in cols and len(cols[f"{planner}.status"]):
        status = int(np.asarray(cols[f"{planner}.status"])[-1])
    if planner and f"{planner}.reason_code" in cols and len(cols[f"{planner}.reason_code"]):
        from .summary import planner_reason

        code = int(np.asarray(cols[f"{planner}.reason_code"])[-1])
        text = planner_reason(code)
    outcome, reason = transport_outcome(
        arrived_s=arrived,
        latched_s=latched_s,
        end_s=float(t[-1]) if t.size else math.nan,
        collisions=collisions,
        violations=viol,
        workspace=workspace,
        planner_status=status,
        planner_reason_code=code,
        planner_reason=text,
    )
    return {
        "success": outcome == "reached",
        "outcome": outcome,
        "outcome_reason": reason,
        "reached_goal_strict": math.isfinite(arrived),
        "transport_time_strict_s": arrived,
        "load_settled_time_s": float(t[k_load]) if k_load is not None else math.nan,
        "max_rope_angle_deg": float(np.max(theta)) if theta.size else math.nan,
        "residual_rope_angle_deg": float(np.max(theta[after])) if after.any() else math.nan,
        "bound_violations": len(viol),
        "bound_violation_max_depth_m": max((v.depth_m for v in viol), default=0.0),
        "bound_violation_events": [v.__dict__ for v in viol],
    }


def _speed(t: np.ndarray, x: np.ndarray, y: np.ndarray) -> np.ndarray:
    """Horizontal speed of a recorded position by central differences [m/s]."""
    if t.size < 2:
        return np.zeros(t.shape)
    with np.errstate(divide="ignore", invalid="ignore"):  # repeated times: NaN, not at rest
        return np.hypot(np.gradient(x, t), np.gradient(y, t))
