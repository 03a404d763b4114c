"""Print the evidence for the default crane parameterisation (docs/model.md).

Compares the LQR gains printed in §4.4 of the paper with those that
python-control's ``lqr`` computes from the printed Q and R under several
readings of Table 1 and eq. (12). Run: ``.venv/bin/python scripts/gain_evidence.py``.
"""

from __future__ import annotations

import control
import numpy as np

PRINTED = {
    ("x", 1): [3.1623, 1.1746, 13.9871, 0.5470],
    ("y", 1): [3.1623, 0.7775, 13.7073, 0.9018],
    ("x", 2): [22.3607, 3.1368, 3.9146, -1.5658],
    ("y", 2): [22.3607, 2.8927, 4.4057, -0.2216],
}
Q = {1: np.diag([10, 0.01, 200, 0.01]), 2: np.diag([500, 0.01, 20, 0.01])}
K = {"x": 0.2242, "y": 0.1118}


def matrices(k: float, t: float, g: float, k_in_b2: bool, l_rope: float = 0.65, d: float = 1e-7):
    a = np.array(
        [
            [0, 1, 0, 0],
            [0, -1 / t, 0, 0],
            [0, 0, 0, 1],
            [0, -1 / (t * l_rope), -g / l_rope, -d / l_rope**2],
        ]
    )
    b = np.array([[0], [(k if k_in_b2 else 1.0) / t], [0], [k / (t * l_rope)]])
    return a, b


READINGS = [
    ("as printed: T=0.01 s, B2=1/T, g=9.81", 0.01, 9.81, False),
    ("T=0.01 s, K in both rows, g=9.81", 0.01, 9.81, True),
    ("T=0.1 s, B2=1/T, g=9.8", 0.1, 9.8, False),
    ("T=0.1 s, K in both rows, g=9.81", 0.1, 9.81, True),
    ("T=0.1 s, K in both rows, g=9.80665", 0.1, 9.80665, True),
    ("T=0.1 s, K in both rows, g=9.8 (default)", 0.1, 9.8, True),
]


def main() -> None:
    print("| reading | gains matching the print (of 16) | computed gains (X1; Y1; X2; Y2) |")
    print("|---|---|---|")
    for label, t, g, both in READINGS:
        hits = 0
        rows = []
        for ax, case in (("x", 1), ("y", 1), ("x", 2), ("y", 2)):
            a, b = matrices(K[ax], t, g, both)
            f = np.round(control.lqr(a, b, Q[case], 1.0)[0].ravel(), 4)
            hits += int(np.sum(np.abs(f - PRINTED[(ax, case)]) < 5e-5))
            rows.append(" ".join(f"{v:.4f}" for v in f))
        print(f"| {label} | {hits} | {'; '.join(rows)} |")


if __name__ == "__main__":
    main()
