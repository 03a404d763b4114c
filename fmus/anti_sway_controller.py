"""AntiSwayController.fmu: trapezoid + notch + LQR, the 2-DOF controller (core: controller)."""

from __future__ import annotations

import re
from typing import Any

from crane_cosim.crane_components.controller import (
    MODES,
    SHAPERS,
    ControllerConfig,
    LqrWeights,
    keep_in_box,
)
from crane_cosim.crane_components.controller import AntiSwayController as ControllerCore
from crane_cosim.crane_components.errors import ParameterError
from crane_cosim.crane_components.params import DEFAULT_PARAMETERS, CraneParameters
from crane_cosim.fmus._common import crane_parameter_vars
from crane_cosim.fmus._slave import CraneSlave, Var

__all__ = ["EXTENSION_PARAMETERS", "AntiSwayController"]

_KEEP_IN_DOC = (
    "keep the load inside the workspace: clamp NP to the workspace less the load and the "
    "margins, and invert the hoist lag (issue 13; off: the paper)"
)
_KEEP_IN = (  # name, vr, type, start, unit, description (the keep-in option, issue 13)
    ("keep_in", 419, "Boolean", False, "", _KEEP_IN_DOC),
    ("wall_margin", 420, "Real", 0.004, "m", "keep_in: gap to the side walls (< arrive_tol)"),
    ("top_margin", 421, "Real", 0.001, "m", "keep_in: gap of the load's top to the top"),
    ("x_size", 422, "Real", 1.2, "m", "keep_in: workspace extent in x"),
    ("y_size", 423, "Real", 0.75, "m", "keep_in: workspace extent in y"),
    ("z_size", 424, "Real", 0.35, "m", "keep_in: workspace extent in z"),
    ("load_radius", 425, "Real", 0.05, "m", "keep_in: load column radius"),
    ("load_height", 426, "Real", 0.03, "m", "keep_in: load column height"),
)

#: Parameters beyond the paper (issue 8); the paper's contract is everything else.
EXTENSION_PARAMETERS = (
    "shaper",
    "schedule_L",
    "design_L",
    "ei_vtol",
    "L_scale",
    *(n for n, *_ in _KEEP_IN),
)

_C = ControllerConfig()
_P = DEFAULT_PARAMETERS
_MODEL = ("K_x", "K_y", "T_x", "T_y", "K_z", "T_z", "D_x", "D_y", "L0", "g", "m")
_INPUTS = (  # name, vr, unit, description, start
    ("x_n", 0, "m", "next position NP of the load, x", _P.x0),
    ("y_n", 1, "m", "next position NP, y", _P.y0),
    ("z_n", 2, "m", "next position NP, z", _P.z0),
    ("x_t", 10, "m", "trolley position X", _P.x0),
    ("y_t", 11, "m", "trolley position Y", _P.y0),
    ("vx_t", 12, "m/s", "trolley velocity X", 0.0),
    ("vy_t", 13, "m/s", "trolley velocity Y", 0.0),
    ("alpha", 14, "rad", "swing angle X (load trailing > 0)", 0.0),
    ("beta", 15, "rad", "swing angle Y (load trailing > 0)", 0.0),
    ("dalpha", 16, "rad/s", "swing rate X", 0.0),
    ("dbeta", 17, "rad/s", "swing rate Y", 0.0),
    ("L", 18, "m", "rope length (used only with schedule_L; the paper keeps L0)", _P.L0),
    ("z_load", 19, "m", "load height (bottom face)", _P.z0),
)
_OUTPUTS = (
    ("u_x", 100, "V", "girder X servo voltage"),
    ("u_y", 101, "V", "cart Y servo voltage"),
    ("u_z", 102, "V", "hoist servo voltage"),
    ("x_r", 103, "m", "reference trolley position X"),
    ("y_r", 104, "m", "reference trolley position Y"),
    ("z_r", 105, "m", "reference load height"),
    ("vx_r", 106, "m/s", "reference trolley velocity X"),
    ("vy_r", 107, "m/s", "reference trolley velocity Y"),
)
_OUT_NAMES = tuple(n for n, *_ in _OUTPUTS)
_GAIN_UNITS = ("V/m", "V.s/m", "V/rad", "V.s/rad")
_SHAPER_DOC = "feed-forward filter: 0 notch (paper), 1 none, 2 ZV, 3 ZVD, 4 EI"
_SCHEDULE_DOC = "schedule notch/shaper, LQR gains and reference model on the input L"
_DESIGN_L_DOC = "rope length of the fixed design (notch/shaper/gains); 0 = L0 (paper)"
_L_SCALE_DOC = "factor on the input L used for scheduling (1 = exact)"


def _keep_in_options(p: dict[str, Any]) -> dict[str, Any]:
    """``ControllerConfig`` options of the keep-in parameters (none when off)."""
    if not p["keep_in"]:
        return {}
    for name in ("x_size", "y_size", "z_size", "load_radius", "load_height"):
        if not p[name] > 0.0:
            raise ParameterError(name, p[name], "must be > 0")
    box = keep_in_box(
        p["x_size"],
        p["y_size"],
        p["z_size"],
        p["load_radius"],
        p["load_height"],
        p["wall_margin"],
        p["top_margin"],
    )
    return {"keep_in": box, "hoist_lag_ff": True}


class _Measurement:
    """The controller core's measurement: attribute access to the adapter's input dict."""


class AntiSwayController(CraneSlave):
    """FMI adapter of :class:`crane_cosim.crane_components.controller.AntiSwayController`."""

    DESCRIPTION = "2-DOF anti-sway controller: trapezoidal reference, notch filter, LQR"
    STEP_SIZE = 1e-3
    STOP_TIME = 40.0
    VARIABLES = (
        *(Var(n, vr, "Real", "input", s, u, d) for n, vr, u, d, s in _INPUTS),
        *(Var(n, vr, "Real", "output", None, u, d) for n, vr, u, d in _OUTPUTS),
        *crane_parameter_vars(200, _MODEL),
        *(
            Var(f"Q[{i + 1}]", 400 + i, "Real", "parameter", q, "", f"LQR weight {i + 1}")
            for i, q in enumerate(_C.weights.Q)
        ),
        Var("R", 404, "Real", "parameter", _C.weights.R, "", "LQR input weight [1/V2]"),
        Var(
            "mode", 405, "Integer", "parameter", MODES.index(_C.mode), "", "0 feed-forward, 1 2-DOF"
        ),
        Var("v_max_x", 406, "Real", "parameter", _C.v_max_x, "m/s", "reference speed limit X"),
        Var("v_max_y", 407, "Real", "parameter", _C.v_max_y, "m/s", "reference speed limit Y"),
        Var("v_max_z", 408, "Real", "parameter", _C.v_max_z, "m/s", "reference speed limit Z"),
        Var("a_max", 409, "Real", "parameter", _C.a_max_x, "m/s2", "reference acceleration X, Y"),
        Var("a_max_z", 410, "Real", "parameter", _C.a_max_z, "m/s2", "reference acceleration Z"),
        Var("u_max", 411, "Real", "parameter", _C.u_max, "V", "servo voltage saturation"),
        Var("notch", 412, "Boolean", "parameter", _C.notch, "", "apply the notch filter"),
        Var("control_period", 413, "Real", "parameter", 1e-3, "s", "controller tick h"),
        Var("shaper", 414, "Integer", "parameter", 0, "", _SHAPER_DOC),
        Var("schedule_L", 415, "Boolean", "parameter", False, "", _SCHEDULE_DOC),
        Var("design_L", 416, "Real", "parameter", 0.0, "m", _DESIGN_L_DOC),
        Var("ei_vtol", 417, "Real", "parameter", _C.ei_vtol, "", "EI shaper's tolerable vibration"),
        Var("L_scale", 418, "Real", "parameter", _C.L_scale, "", _L_SCALE_DOC),
        *(Var(n, vr, t, "parameter", s, u, d) for n, vr, t, s, u, d in _KEEP_IN),
        *(
            Var(f"F_{a}[{i + 1}]", b + i, "Real", "calculatedParameter", None, u, f"LQR gain {a}")
            for a, b in (("x", 500), ("y", 510))
            for i, u in enumerate(_GAIN_UNITS)
        ),
    )

    def make_core(self, p: dict[str, Any]) -> ControllerCore:
        if not 0 <= p["mode"] < len(MODES):
            raise ParameterError("mode", p["mode"], "must be 0 (feed-forward) or 1 (2-DOF)")
        if not 0 <= p["shaper"] < len(SHAPERS):
            raise ParameterError("shaper", p["shaper"], f"must be 0..{len(SHAPERS) - 1} {SHAPERS}")
        if p["design_L"] < 0.0:
            raise ParameterError("design_L", p["design_L"], "must be > 0 (or 0 for L0)")
        config = ControllerConfig(
            mode=MODES[p["mode"]],
            weights=LqrWeights(Q=tuple(p[f"Q[{i}]"] for i in range(1, 5)), R=p["R"]),
            v_max_x=p["v_max_x"],
            v_max_y=p["v_max_y"],
            v_max_z=p["v_max_z"],
            a_max_x=p["a_max"],
            a_max_y=p["a_max"],
            a_max_z=p["a_max_z"],
            u_max=p["u_max"],
            notch=p["notch"],
            shaper=SHAPERS[p["shaper"]],
            schedule_L=p["schedule_L"],
            design_L=p["design_L"] or None,
            ei_vtol=p["ei_vtol"],
            L_scale=p["L_scale"],
            **_keep_in_options(p),
        )
        params = CraneParameters(**{n: p[n] for n in _MODEL})
        self.memo["u"] = (0.0, 0.0, 0.0)
        self.memo["gains"] = None  # the calculated parameters, filled once from the new core
        self._h_checked, self._n_ticks = None, 0  # the step-size check, per new core
        self._meas = _Measurement()
        return ControllerCore(params, config, p["control_period"])

    def _build(self) -> bool:
        ok = super()._build()  # the core numbers Q from 0, the FMU from 1: translate
        self.failure = re.sub(r"'Q\[(\d)\]'", lambda m: f"'Q[{int(m[1]) + 1}]'", self.failure)
        return ok

    def step_core(self, t: float, h: float, u: dict[str, Any]) -> None:
        if h != self._h_checked:  # checked once per distinct communication step
            n = round(h / self.core.h)
            if n < 1 or abs(n * self.core.h - h) > 1e-9 * h:
                raise ParameterError("step size", h, f"must be a multiple of {self.core.h} s")
            self._h_checked, self._n_ticks = h, n
        meas = self._meas
        if meas.__dict__ is not u:  # the live input dict, read as attributes (no copy)
            meas.__dict__ = u
        target, step, m = (u["x_n"], u["y_n"], u["z_n"]), self.core.step, self.memo
        for _ in range(self._n_ticks):  # inputs held over the communication step
            m["u"] = step(target, meas)

    def read_outputs(self) -> dict[str, Any]:
        c = self.core
        if c.time == 0.0:  # before the first step the reference rests at the measurement
            v = self.values
            ref = (v["x_t"], v["y_t"], v["z_load"], 0.0, 0.0)
        else:
            ref = c.reference
        out = dict(zip(_OUT_NAMES, (*self.memo["u"], *ref), strict=True))
        gains = self.memo.get("gains")
        if gains is None:  # fixed after initialisation: built once, not every step
            gains = self.memo["gains"] = {
                f"F_{a}[{i + 1}]": float(F[i])
                for a, F in (("x", c.F_x), ("y", c.F_y))
                for i in range(4)
            }
        out.update(gains)
        return out
