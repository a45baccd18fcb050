"""The paper's published numbers and claims, to set beside ours.

``STEP_TABLES`` holds its Tables 7-10 (section 4.1: rise time, overshoot and
settling time of the step response per axis and controller), transcribed. The
notes (section 4) warn that 0.50 % overshoot appears in some twenty cells and looks
like a placeholder, and that Tables 3/7 and 4/10 disagree in two cells; we show
the section-4 tables (7-10) as printed.

``CLAIMS`` lists the qualitative statements of its sections 4.1 and 4.2 that
:mod:`comparisons.analysis` checks against our numbers.
"""
from __future__ import annotations

import csv
import io

LABELS = {"pid": "PID", "lqr": "LQR", "fbl_pp": "FBL+PP", "fbl_lqr": "FBL+LQR", "smc": "SMC", "msmc": "MSMC"}
"""Display labels by controller name (the paper's column headings)."""

_TABLES_7_10 = """\
axis,metric,unit,PID,LQR,FBL+PP,FBL+LQR,SMC,MSMC
x,rise_time,s,0.78,0.72,1.73,0.60,0.99,0.70
x,overshoot,%,0.50,3.64,2.57,8.15,0.03,0.50
x,settling_time,s,1.41,1.22,2.78,1.77,1.99,1.48
y,rise_time,s,0.87,0.72,2.72,0.60,1.15,1.15
y,overshoot,%,0.50,3.64,0,8.15,0.5,0.50
y,settling_time,s,1.80,1.21,4.94,1.77,2.11,2.07
z,rise_time,s,0.64,1.52,1.73,0.60,0.59,0.60
z,overshoot,%,0.50,4.73,2.57,8.15,0.50,0.50
z,settling_time,s,1.26,2.25,2.9,1.76,1.10,1.11
psi,rise_time,s,0.28,0.68,1.13,0.12,0.48,0.48
psi,overshoot,%,0.32,0.50,0.50,0.50,0.50,0.50
psi,settling_time,s,0.63,1.04,2.1,0.22,0.85,0.86
"""


def _parse() -> dict[tuple[str, str], dict[str, float]]:
    by_label = {label: name for name, label in LABELS.items()}
    out = {}
    for row in csv.DictReader(io.StringIO(_TABLES_7_10)):
        out[(row["axis"], row["metric"])] = {by_label[label]: float(row[label]) for label in LABELS.values()}
    return out


STEP_TABLES: dict[tuple[str, str], dict[str, float]] = _parse()
"""``STEP_TABLES[(axis, metric)][controller]``: axis x, y, z, psi; metric rise_time [s],
overshoot [%], settling_time [s]; controller names as in ``controllers.NAMES``."""

TABLE_NUMBERS = {"x": 7, "y": 8, "z": 9, "psi": 10}
"""The paper's table number per axis."""
FIGURE_NUMBERS = {"x": 13, "y": 14, "z": 15, "psi": 16}
"""The paper's step-overlay figure number per axis."""
TRACKING_FIGURES = {"pid": 2, "lqr": 4, "fbl_pp": 6, "fbl_lqr": 8, "smc": 10, "msmc": 12}
"""The paper's trajectory-tracking figure number per controller."""
