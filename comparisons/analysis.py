"""From outcomes to conclusions: tables, rankings, the paper's claims checked, and a discussion.

Nothing here is written in advance: every sentence of the discussion is built
from the measured numbers. The paper's qualitative statements (its sections
4.1, 4.2 and 5) are encoded as tests (:data:`STEP_CLAIMS`, tracking claims in
:func:`tracking_claims`) that are evaluated on our numbers, and, for the step
claims, on the paper's own Tables 7-10 too, so a statement its own tables do not
support is visible as such.

Conventions: a run that diverged or failed, and a step that never settled (or
never reached 90 %), counts as the worst value when ranking and when checking a
claim; the evidence says so.
"""
from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np
from scipy import stats

from .config import Study, ScenarioSpec
from .metrics import AXES, step_axes
from .paper import LABELS, STEP_TABLES, TABLE_NUMBERS
from .runner import RunOutcome

STEP_METRICS = (("rise_time", "rise_time_s", "Rise time (s)"),
                ("overshoot", "overshoot_pct", "Overshoot (%)"),
                ("settling_time", "settling_time_s", "Settling time (s)"))
"""(paper name, metrics column, row label) of the step tables, in the paper's order."""
AXIS_LABELS = {"x": "x(t)", "y": "y(t)", "z": "z(t)", "psi": "ψ(t)"}


class Results:
    """The outcomes of a study, indexed by (variant, scenario, controller)."""

    def __init__(self, study: Study, outcomes: list[RunOutcome]) -> None:
        self.study = study
        self.outcomes = outcomes
        self._index = {(o.variant, o.scenario, o.controller): o for o in outcomes}

    def get(self, variant: str, scenario: str, controller: str) -> RunOutcome | None:
        return self._index.get((variant, scenario, controller))

    def runs(self, variant: str, scenario: ScenarioSpec) -> list[RunOutcome]:
        return [o for c in scenario.controllers if (o := self.get(variant, scenario.name, c)) is not None]

    @property
    def step_scenarios(self) -> list[ScenarioSpec]:
        return [s for s in self.study.scenarios if s.is_step]

    @property
    def tracking_scenarios(self) -> list[ScenarioSpec]:
        return [s for s in self.study.scenarios if not s.is_step]

    def value(self, variant: str, scenario: str, controller: str, axis: str, column: str) -> float:
        o = self.get(variant, scenario, controller)
        return float("nan") if o is None else o.metric(axis, column)


# -- formatting -------------------------------------------------------------------------------------

def fmt(value: float, digits: int = 2) -> str:
    """A number for a table, ``–`` for NaN."""
    if value is None or not math.isfinite(value):
        return "–"
    return f"{value:.{digits}f}"


def fmt_sig(value: float, sig: int = 3) -> str:
    if value is None or not math.isfinite(value):
        return "–"
    return f"{value:.{sig}g}"


def step_value_text(outcome: RunOutcome | None, axis: str, column: str) -> str:
    """Our value of a step metric, or why there is none (diverged, error, not settled)."""
    if outcome is None:
        return "not run"
    if outcome.failed:
        return outcome.status_text()
    v = outcome.metric(axis, column)
    if not math.isfinite(v):
        return {"settling_time_s": "not settled", "rise_time_s": "not reached"}.get(column, "–")
    return fmt(v)


def one_line(text: str) -> str:
    """A (possibly multi-line) message on one line, whole: whitespace runs become one space."""
    return " ".join(text.split())


def shorten(text: str, width: int) -> str:
    """``text`` on one line, cut at a word boundary with "…" if longer than ``width`` characters."""
    text = one_line(text)
    if len(text) <= width:
        return text
    cut = text[: width - 1]
    if " " in cut and not text[width - 1].isspace():
        cut = cut[: cut.rindex(" ")]
    return cut.rstrip(" ,;:") + "…"


def worst_if_missing(v: float) -> float:
    return v if math.isfinite(v) else math.inf


# -- step tables --------------------------------------------------------------------------------------

@dataclass
class Table:
    """A table of text cells: ``header`` and ``rows`` (first column is the row label)."""

    title: str
    header: list[str]
    rows: list[list[str]]
    note: str = ""
    anchor: str = ""


def step_tables(results: Results, variant: str, scenario: ScenarioSpec) -> list[Table]:
    """The paper's Tables 7-10 layout: one table per stepping axis, rows rise/overshoot/settling
    (+ steady-state error), one column per controller, ``ours (paper p)`` in each cell."""
    compare = results.study.report.compare_to_paper
    ctrls = scenario.controllers
    tables = []
    for axis in step_axes(scenario.reference):
        rows = []
        for paper_name, column, label in STEP_METRICS:
            row = [label]
            for c in ctrls:
                text = step_value_text(results.get(variant, scenario.name, c), axis, column)
                if compare:
                    text += f" (paper {STEP_TABLES[(axis, paper_name)][c]:.2f})"
                row.append(text)
            rows.append(row)
        unit = "deg" if axis == "psi" else "m"
        row = [f"Steady-state error ({unit})"]
        for c in ctrls:
            o = results.get(variant, scenario.name, c)
            if o is None or o.failed:
                row.append(step_value_text(o, axis, "steady_state_error"))
            else:
                v = o.metric(axis, "steady_state_error")
                row.append(fmt_sig(math.degrees(v) if axis == "psi" else v, 2))
        rows.append(row)
        tables.append(Table(
            title=f"{AXIS_LABELS[axis]} step response, {results.study.variant(variant).label}",
            header=[AXIS_LABELS[axis]] + [LABELS[c] for c in ctrls], rows=rows,
            note=(f"As the paper's Table {TABLE_NUMBERS[axis]}; " if compare else "")
                 + "times from the step, overshoot relative to the step size; steady-state error "
                   f"over the last {results.study.metrics.steady_state_window:g} s (not in the paper)."))
    return tables


# -- tracking tables ----------------------------------------------------------------------------------

def tracking_table(results: Results, variant: str, scenario: ScenarioSpec) -> Table:
    """Per controller: status, RMS and peak position error, per-axis RMS, effort, chattering."""
    header = ["Controller", "status", "RMS |e| (m)", "peak |e| (m)", "RMS e_x (m)", "RMS e_y (m)",
              "RMS e_z (m)", "RMS e_ψ (deg)", "effort (N² s)", "chattering (N/s)", "limited (% of time)"]
    rows = []
    for c in scenario.controllers:
        o = results.get(variant, scenario.name, c)
        if o is None:
            rows.append([LABELS[c], "not run"] + ["–"] * (len(header) - 2))
            continue
        m = o.metric
        rows.append([LABELS[c], o.status_text(), fmt_sig(m("position", "rms_error")),
                     fmt_sig(m("position", "peak_error")), fmt_sig(m("x", "rms_error")),
                     fmt_sig(m("y", "rms_error")), fmt_sig(m("z", "rms_error")),
                     fmt_sig(math.degrees(m("psi", "rms_error"))), fmt_sig(m("x", "control_effort_N2s")),
                     fmt_sig(m("x", "chattering_N_per_s")), fmt_sig(m("x", "limited_time_pct"), 2)])
    return Table(title=f"Tracking, {scenario.label}, {results.study.variant(variant).label}", header=header,
                 rows=rows, note=f"Errors after the first {results.study.metrics.transient:g} s (transient); "
                                 "effort, chattering and the time the rotors limited the inputs over the whole run "
                                 "(definitions in Setup).")


def status_table(results: Results) -> Table:
    """Every run's status and wall time: rows controllers, columns variant x scenario."""
    study = results.study
    cols = [(v, s) for v in study.variants for s in study.scenarios]
    header = ["Controller"] + [f"{v.label}: {s.label}" for v, s in cols]
    ctrls = list(study.controllers) + [c for s in study.scenarios for c in s.controllers if c not in study.controllers]
    rows = []
    for c in dict.fromkeys(ctrls):
        row = [LABELS[c]]
        for v, s in cols:
            o = results.get(v.name, s.name, c)
            row.append("not run" if o is None else f"{o.status_text()} ({o.wall_time:.2f} s)")
        rows.append(row)
    return Table(title="Runs", header=header, rows=rows,
                 note="Status of each run and its wall time (simulation, metrics, CSV).")


# -- rankings -----------------------------------------------------------------------------------------

@dataclass
class Ranking:
    """Ranks of the controllers on many metrics (1 = best, lower value is better)."""

    controllers: list[str]
    metrics: list[str]
    values: np.ndarray            # (metrics, controllers), NaN = missing
    ranks: np.ndarray             # (metrics, controllers), NaN = not ranked (failed)

    def mean_rank(self) -> dict[str, float]:
        """Mean rank per controller, failed entries counted as last."""
        filled = np.where(np.isfinite(self.ranks), self.ranks, len(self.controllers))
        return {c: float(np.mean(filled[:, j])) for j, c in enumerate(self.controllers)}


def _rank(values: np.ndarray) -> np.ndarray:
    """Ranks (1 = smallest, ties share the lowest rank); NaN stays NaN."""
    out = np.full(values.shape, np.nan)
    ok = np.isfinite(values)
    if ok.any():
        out[ok] = stats.rankdata(values[ok], method="min")
    return out


def ranking(results: Results, variant: str) -> Ranking:
    """Rank every controller on every step metric (per axis) and tracking metric (per scenario)."""
    ctrls = list(results.study.controllers)
    names, rows = [], []
    for sc in results.step_scenarios:
        for axis in step_axes(sc.reference):
            for _, column, label in STEP_METRICS:
                names.append(f"{sc.label}: {AXIS_LABELS[axis]} {label.split(' (')[0].lower()}")
                rows.append([results.value(variant, sc.name, c, axis, column) for c in ctrls])
    for sc in results.tracking_scenarios:
        names.append(f"{sc.label}: RMS position error")
        rows.append([results.value(variant, sc.name, c, "position", "rms_error") for c in ctrls])
        names.append(f"{sc.label}: peak position error")
        rows.append([results.value(variant, sc.name, c, "position", "peak_error") for c in ctrls])
    for sc in results.study.scenarios:
        names.append(f"{sc.label}: control effort")
        rows.append([results.value(variant, sc.name, c, "x", "control_effort_N2s") for c in ctrls])
    values = np.array(rows, dtype=float) if rows else np.zeros((0, len(ctrls)))
    ranks = np.array([_rank(r) for r in values]) if rows else values.copy()
    return Ranking(ctrls, names, values, ranks)


def ranking_table(r: Ranking, title: str) -> Table:
    header = ["Metric"] + [f"#{i}" for i in range(1, len(r.controllers) + 1)]
    rows = []
    for i, name in enumerate(r.metrics):
        order = [j for j in np.argsort(np.where(np.isfinite(r.values[i]), r.values[i], np.inf), kind="stable")]
        cells = []
        for j in order:
            v = r.values[i, j]
            cells.append(f"{LABELS[r.controllers[j]]} ({fmt_sig(v)})" if math.isfinite(v)
                         else f"{LABELS[r.controllers[j]]} (–)")
        rows.append([name] + cells)
    mean = r.mean_rank()
    order = sorted(mean, key=lambda c: mean[c])
    rows.append(["Mean rank"] + [f"{LABELS[c]} ({mean[c]:.2f})" for c in order])
    return Table(title=title, header=header, rows=rows,
                 note="Best first, value in brackets (s, %, m or N² s); – = diverged, error, not settled, "
                      "not reached or not run, ranked last.")


# -- comparison with the paper --------------------------------------------------------------------------

@dataclass
class Agreement:
    """Our step metrics against the paper's Tables 7-10, one axis and metric."""

    axis: str
    metric: str
    paper_best: str
    our_best: str | None
    rho: float
    n: int


def agreement(results: Results, variant: str, scenario: ScenarioSpec) -> list[Agreement]:
    """Best controller and Spearman's rank correlation, ours vs the paper, per axis and metric."""
    out = []
    ctrls = [c for c in scenario.controllers]
    for axis in step_axes(scenario.reference):
        for paper_name, column, _ in STEP_METRICS:
            paper = STEP_TABLES[(axis, paper_name)]
            ours = {c: results.value(variant, scenario.name, c, axis, column) for c in ctrls}
            paper_best = min(ctrls, key=lambda c: paper[c])
            finite = [c for c in ctrls if math.isfinite(ours[c])]
            our_best = min(finite, key=lambda c: ours[c]) if finite else None
            rho = float("nan")
            if len(finite) >= 3:
                a = [paper[c] for c in finite]
                b = [ours[c] for c in finite]
                if len(set(a)) > 1 and len(set(b)) > 1:
                    rho = float(stats.spearmanr(a, b).statistic)
            out.append(Agreement(axis, paper_name, paper_best, our_best, rho, len(finite)))
    return out


def agreement_table(items: list[Agreement], title: str) -> Table:
    header = ["Axis", "Metric", "paper's best", "our best", "same?", "Spearman ρ (n)"]
    rows = []
    for a in items:
        same = "yes" if a.our_best == a.paper_best else "no"
        rho = "undefined (ties)" if not math.isfinite(a.rho) else f"{a.rho:+.2f}"
        rows.append([AXIS_LABELS[a.axis], a.metric.replace("_", " "), LABELS[a.paper_best],
                     LABELS[a.our_best] if a.our_best else "none", same, f"{rho} ({a.n})"])
    return Table(title=title, header=header, rows=rows,
                 note="ρ = +1: we order the controllers exactly as the paper; 0: no relation; −1: reversed. "
                      "Over the controllers with a finite value; the paper's tied 0.50 % overshoots make ρ weak "
                      "for overshoot.")


# -- claims -------------------------------------------------------------------------------------------

@dataclass
class Verdict:
    """A claim checked on one set of numbers: holds on ``hits`` of ``total`` cases.

    ``unavailable``: why the claim cannot be checked, e.g. ``("LQR, FBL+LQR not run",
    "PID diverged")``: runs it needs are missing, failed or diverged. Then the verdict is
    "cannot be checked (...)" whatever ``hits`` says (a failed run is not evidence).
    """

    hits: int
    total: int
    evidence: str
    instead: dict = field(default_factory=dict)   # case -> who it holds for instead (extreme claims)
    unavailable: tuple = ()

    @property
    def kind(self) -> str:
        """``holds``, ``partly``, ``does not hold`` or ``cannot be checked``."""
        if self.unavailable or self.total == 0:
            return "cannot be checked"
        if self.hits == self.total:
            return "holds"
        if self.hits == 0:
            return "does not hold"
        return "partly"

    @property
    def text(self) -> str:
        kind = self.kind
        if kind == "cannot be checked":
            return f"cannot be checked ({'; '.join(self.unavailable)})" if self.unavailable else kind
        if kind == "partly":
            return f"partly ({self.hits} of {self.total})"
        return kind

    @property
    def cell(self) -> str:
        """Verdict and evidence, for a table cell or a terminal line."""
        return f"{self.text}: {self.evidence}" if self.evidence else self.text


ALL_CONTROLLERS = tuple(LABELS)
"""Every controller of the paper: a claim about the best or worst of them needs all of them."""


def unavailable_runs(results: "Results", variant: str, scenario: ScenarioSpec, needs,
                     where: str = "") -> list[str]:
    """Why the runs a claim needs are not usable: ``["LQR, FBL+LQR not run", "PID diverged"]``.

    A run is unusable if the scenario does not include the controller (or it has no outcome),
    if it diverged or if it failed with an error. ``where`` (e.g. `` on helix``) is appended.
    """
    groups: dict[str, list[str]] = {}
    for c in needs:
        o = results.get(variant, scenario.name, c) if c in scenario.controllers else None
        if o is None:
            why = "not run"
        elif o.status == "diverged":
            why = "diverged"
        elif o.failed:
            why = "failed with an error"
        else:
            continue
        groups.setdefault(why, []).append(LABELS[c])
    return [f"{', '.join(names)} {why}{where}" for why, names in groups.items()]


@dataclass
class Claim:
    """A statement of the paper, how we test it, and the verdicts."""

    id: str
    quote: str
    test: str
    paper: Verdict | None = None
    ours: dict = field(default_factory=dict)   # variant name -> Verdict
    needs: tuple = ALL_CONTROLLERS              # the controllers whose runs the claim needs


def _step_values(results: Results, variant: str, scenario: ScenarioSpec) -> dict:
    """values[metric][axis][controller] of our step runs (paper metric names; NaN = missing)."""
    out: dict = {}
    for paper_name, column, _ in STEP_METRICS:
        out[paper_name] = {axis: {c: results.value(variant, scenario.name, c, axis, column)
                                  for c in scenario.controllers}
                           for axis in step_axes(scenario.reference)}
    return out


def _paper_values(ctrls: list[str], axes) -> dict:
    """values[metric][axis][controller] of the paper's Tables 7-10, for these controllers and axes."""
    out: dict = {}
    for (axis, metric), row in STEP_TABLES.items():
        if axis in axes:
            out.setdefault(metric, {})[axis] = {c: row[c] for c in ctrls}
    return out


def _unit(metric: str) -> str:
    return "%" if metric == "overshoot" else " s"


def _not_in(values: dict, ctrls) -> tuple[str, ...]:
    """``("LQR, FBL+LQR not run",)`` for the controllers of ``ctrls`` that have no values."""
    present = {c for rows in values.values() for row in rows.values() for c in row}
    missing = [LABELS[c] for c in ctrls if c not in present]
    return (f"{', '.join(missing)} not run",) if missing else ()


def _extreme_claim(values: dict, metric: str, ctrl: str, largest: bool) -> Verdict:
    missing = _not_in(values, ALL_CONTROLLERS)
    if missing:   # "the best of them all" needs them all
        return Verdict(0, 0, "", unavailable=missing)
    hits, parts, instead = 0, [], {}
    for axis, row in values[metric].items():
        filled = {c: worst_if_missing(v) for c, v in row.items()}
        target = (max if largest else min)(filled.values())
        ok = filled[ctrl] == target
        hits += ok
        who = (max if largest else min)(filled, key=lambda c: filled[c])
        if not ok:
            instead[axis] = who
        parts.append(f"{axis}: {LABELS[ctrl]} {fmt(row[ctrl])}{_unit(metric)}"
                     + ("" if ok else f", {LABELS[who]} {fmt(row[who])}{_unit(metric)}"))
    total = len(parts)
    return Verdict(hits, total, "; ".join(parts), instead)


def _threshold_claim(values: dict, metric: str, ctrls: tuple[str, ...], lo: float, hi: float) -> Verdict:
    missing = _not_in(values, ctrls)
    if missing:
        return Verdict(0, 0, "", unavailable=missing)
    hits, total, parts = 0, 0, []
    for c in ctrls:
        for axis, row in values[metric].items():
            v = row[c]
            total += 1
            ok = math.isfinite(v) and lo < v <= hi
            hits += ok
            if not ok:
                parts.append(f"{LABELS[c]} {axis}: {fmt(v)}{_unit(metric)}")
    evidence = ("every case in range" if not parts else "outside: " + "; ".join(parts))
    return Verdict(hits, total, evidence)


def step_claims(study: Study) -> list[tuple[Claim, callable]]:
    """The section-4.1 claims with the function that checks one set of values."""
    r = study.report
    none, small = r.almost_no_overshoot_pct, r.small_overshoot_pct
    return [
        (Claim("S1", "FBL+LQR has the best overall performance for the four output variables regarding "
                     "rise time", "FBL+LQR has the shortest rise time, per axis"),
         lambda v: _extreme_claim(v, "rise_time", "fbl_lqr", largest=False)),
        (Claim("S2", "… and settling time", "FBL+LQR has the shortest settling time, per axis"),
         lambda v: _extreme_claim(v, "settling_time", "fbl_lqr", largest=False)),
        (Claim("S3", "However, it [FBL+LQR] has bad overshoot", "FBL+LQR has the largest overshoot, per axis"),
         lambda v: _extreme_claim(v, "overshoot", "fbl_lqr", largest=True)),
        (Claim("S4", "The PID, SMC, and MSMC … almost overshoot is neglected at all in all the cases",
               f"overshoot ≤ {none:g} % for PID, SMC and MSMC on every axis", needs=("pid", "smc", "msmc")),
         lambda v: _threshold_claim(v, "overshoot", ("pid", "smc", "msmc"), -math.inf, none)),
        (Claim("S5", "The LQR controller … suffered from a small overshoot",
               f"LQR overshoot between {none:g} % and {small:g} %, per axis", needs=("lqr",)),
         lambda v: _threshold_claim(v, "overshoot", ("lqr",), none, small)),
        (Claim("S6", "The FBL with pole placement had the worst performance concerning … the rise",
               "FBL+PP has the longest rise time, per axis"),
         lambda v: _extreme_claim(v, "rise_time", "fbl_pp", largest=True)),
        (Claim("S7", "… and settling time", "FBL+PP has the longest settling time, per axis"),
         lambda v: _extreme_claim(v, "settling_time", "fbl_pp", largest=True)),
        (Claim("S8", "… yet it [FBL+PP] had almost no overshoot", f"FBL+PP overshoot ≤ {none:g} % on every axis",
               needs=("fbl_pp",)),
         lambda v: _threshold_claim(v, "overshoot", ("fbl_pp",), -math.inf, none)),
    ]


def _mean_ranks_from(values: dict, ctrls: list[str]) -> dict[str, float]:
    rows = []
    for metric in values:
        for axis, row in values[metric].items():
            rows.append(stats.rankdata([worst_if_missing(row[c]) for c in ctrls], method="min"))
    return {c: float(np.mean([r[j] for r in rows])) for j, c in enumerate(ctrls)} if rows else {}


def _controllers_of(values: dict) -> list[str]:
    """The controllers that have values, in the paper's order."""
    present = {c for rows in values.values() for row in rows.values() for c in row}
    return [c for c in ALL_CONTROLLERS if c in present]


def _mean_ranks_of_all(values: dict) -> tuple[list[str], dict] | Verdict:
    """(controllers, mean step rank of each) when all six ran; else the Verdict to return."""
    missing = _not_in(values, ALL_CONTROLLERS)
    if missing:
        return Verdict(0, 0, "", unavailable=missing)
    ctrls = _controllers_of(values)
    mean = _mean_ranks_from(values, ctrls)
    return (ctrls, mean) if mean else Verdict(0, 0, "")


def _conclusion_claim(values: dict) -> Verdict:
    """S9: PID, LQR and FBL+LQR have the three best mean ranks (of all six controllers)."""
    ranked = _mean_ranks_of_all(values)
    if isinstance(ranked, Verdict):
        return ranked
    ctrls, mean = ranked
    order = sorted(ctrls, key=lambda c: mean[c])
    want = {"pid", "lqr", "fbl_lqr"}
    hits = len(set(order[:3]) & want)
    text = ", ".join(f"{LABELS[c]} {mean[c]:.2f}" for c in order)
    return Verdict(hits, len(want), f"mean rank over all step metrics: {text}")


def _fbl_pp_last(values: dict) -> Verdict:
    """S10: FBL+PP has the worst mean rank (of all six controllers)."""
    ranked = _mean_ranks_of_all(values)
    if isinstance(ranked, Verdict):
        return ranked
    ctrls, mean = ranked
    worst = max(ctrls, key=lambda c: mean[c])
    text = f"worst mean step rank: {LABELS[worst]} {mean[worst]:.2f}"
    if worst != "fbl_pp":
        text += f" (FBL+PP {mean['fbl_pp']:.2f})"
    return Verdict(int(worst == "fbl_pp"), 1, text)


def check_step_claims(results: Results) -> list[Claim]:
    """Section 4.1 and the step part of section 5, on the paper's tables and on ours (first step scenario).

    A claim whose runs (``Claim.needs``) did not run, diverged or failed reads "cannot be checked"
    and says which; the paper's own tables always have all six controllers."""
    if not results.step_scenarios:
        return []
    sc = results.step_scenarios[0]
    pairs = step_claims(results.study)
    pairs.append((Claim("S9", "The best results [step response] are obtained when employing the PID, LQR, and "
                              "FBL control approach using LQR", "PID, LQR and FBL+LQR have the three best mean "
                                                                "ranks over all step metrics"),
                  _conclusion_claim))
    pairs.append((Claim("S10", "… however FBL with pole placement was insufficient",
                        "FBL+PP has the worst mean rank over all step metrics"),
                  _fbl_pp_last))
    paper = _paper_values(list(ALL_CONTROLLERS), step_axes(sc.reference))
    claims = []
    for claim, check in pairs:
        claim.paper = check(paper)
        for v in results.study.variants:
            missing = unavailable_runs(results, v.name, sc, claim.needs)
            claim.ours[v.name] = (Verdict(0, 0, "", unavailable=tuple(missing)) if missing
                                  else check(_step_values(results, v.name, sc)))
        claims.append(claim)
    return claims


def check_tracking_claims(results: Results) -> list[Claim]:
    """Section 4.2 and the tracking part of section 5, per tracking scenario."""
    scen = results.tracking_scenarios
    if not scen:
        return []

    def rms(variant, sc, c):
        return worst_if_missing(results.value(variant, sc.name, c, "position", "rms_error"))

    def per_scenario(variant, needs, predicate, describe):
        """Checked on every tracking scenario; if one lacks a usable run it needs, the claim
        cannot be checked (the evidence still shows the scenarios that have them)."""
        hits, total, parts, unavailable = 0, 0, [], []
        for sc in scen:
            missing = unavailable_runs(results, variant, sc, needs, where=f" on {sc.label}")
            if missing:
                unavailable += missing
                continue
            total += 1
            ok = bool(predicate(variant, sc))
            hits += ok
            parts.append(f"{sc.label}: {describe(variant, sc)}")
        return Verdict(hits, total, "; ".join(parts), unavailable=tuple(unavailable))

    def standing(variant, sc, *ctrls):
        """E.g. 'FBL+LQR #2 (0.0027 m), MSMC #3 (0.0032 m); best SMC (0.0017 m)'."""
        order = sorted(sc.controllers, key=lambda c: rms(variant, sc, c))
        parts = [f"{LABELS[c]} #{order.index(c) + 1} ({fmt_sig(results.value(variant, sc.name, c, 'position', 'rms_error'))} m)"
                 for c in ctrls]
        best = order[0]
        if best not in ctrls:
            parts.append(f"best {LABELS[best]} ({fmt_sig(results.value(variant, sc.name, best, 'position', 'rms_error'))} m)")
        return ", ".join(parts)

    def rank_of(variant, sc, c):
        return sorted(sc.controllers, key=lambda x: rms(variant, sc, x)).index(c) + 1

    defs = [
        ("T1", "The FBL with LQR was the best controller among them all … the tracking was almost perfect",
         "FBL+LQR has the lowest RMS position error",
         ALL_CONTROLLERS, lambda v, sc: rank_of(v, sc, "fbl_lqr") == 1,
         lambda v, sc: standing(v, sc, "fbl_lqr")),
        ("T2", "The performance of the LQR tracking was lower than that of the other controllers",
         "LQR has the highest RMS position error",
         ALL_CONTROLLERS, lambda v, sc: rank_of(v, sc, "lqr") == len(sc.controllers),
         lambda v, sc: standing(v, sc, "lqr") + f" of {len(sc.controllers)}"),
        ("T3", "The FBL with pole placement was slightly better than the LQR",
         "FBL+PP has a lower RMS position error than LQR",
         ("fbl_pp", "lqr"), lambda v, sc: rms(v, sc, "fbl_pp") < rms(v, sc, "lqr"),
         lambda v, sc: f"FBL+PP {fmt_sig(rms(v, sc, 'fbl_pp'))} m vs LQR {fmt_sig(rms(v, sc, 'lqr'))} m"),
        ("T4", "The SMC and the MSMC were also very good in tracking the trajectory",
         "SMC and MSMC both rank in the better half by RMS position error",
         ALL_CONTROLLERS, lambda v, sc: max(rank_of(v, sc, "smc"), rank_of(v, sc, "msmc"))
           <= len(sc.controllers) // 2,
         lambda v, sc: f"SMC #{rank_of(v, sc, 'smc')}, MSMC #{rank_of(v, sc, 'msmc')} of {len(sc.controllers)}"),
        ("T5", "… the SMC suffered from the chattering effect [removed by the MSMC]",
         "SMC's chattering index is at least 5 times MSMC's",
         ("smc", "msmc"), lambda v, sc: _chatter(results, v, sc, "smc") >= 5.0 * _chatter(results, v, sc, "msmc"),
         lambda v, sc: f"SMC {fmt_sig(_chatter(results, v, sc, 'smc'))} N/s vs MSMC "
                       f"{fmt_sig(_chatter(results, v, sc, 'msmc'))} N/s"),
        ("T6", "In the trajectory tracking section … the best results are obtained when employing the FBL "
               "control approach with LQR, and the modified SMC",
         "FBL+LQR and MSMC are the two lowest RMS position errors",
         ALL_CONTROLLERS, lambda v, sc: {rank_of(v, sc, "fbl_lqr"), rank_of(v, sc, "msmc")} == {1, 2},
         lambda v, sc: standing(v, sc, "fbl_lqr", "msmc")),
    ]
    claims = []
    for cid, quote, test, needs, predicate, describe in defs:
        claim = Claim(cid, quote, test, needs=tuple(needs))
        for v in results.study.variants:
            claim.ours[v.name] = per_scenario(v.name, needs, predicate, describe)
        claims.append(claim)
    return claims


def _chatter(results: Results, variant: str, sc: ScenarioSpec, c: str) -> float:
    """Chattering index [N/s] of one run (NaN if it failed or did not run)."""
    return results.value(variant, sc.name, c, "x", "chattering_N_per_s")


def claims_table(claims: list[Claim], results: Results, with_paper: bool) -> Table:
    header = ["", "The paper says", "Tested as"] + (["On the paper's own tables"] if with_paper else []) + \
             [f"Ours, {v.label}" for v in results.study.variants]
    rows = []
    for c in claims:
        row = [c.id, f"“{c.quote}”", c.test]
        if with_paper:
            row.append(c.paper.cell if c.paper else "–")
        for v in results.study.variants:
            verdict = c.ours.get(v.name)
            row.append(verdict.cell if verdict else "–")
        rows.append(row)
    return Table(title="The paper's claims, checked", header=header, rows=rows)


# -- discussion -------------------------------------------------------------------------------------

def _verdict_counts(claims: list[Claim], variant: str) -> dict[str, int]:
    counts = {"holds": 0, "partly": 0, "does not hold": 0, "cannot be checked": 0}
    for c in claims:
        v = c.ours.get(variant)
        if v is None:
            continue
        counts[v.kind] += 1
    return counts


def _cap(text: str) -> str:
    return text[:1].upper() + text[1:]


def _axes_list(axes: list[str]) -> str:
    return ", ".join("ψ" if a == "psi" else a for a in axes)


def _instead_text(instead: dict) -> str:
    """{'x': 'lqr', 'y': 'lqr', 'psi': 'pid'} -> 'LQR on x, y; PID on ψ'."""
    by: dict[str, list[str]] = {}
    for case, who in instead.items():
        by.setdefault(who, []).append(case)
    return "; ".join(f"{LABELS[who]} on {_axes_list(cases)}" for who, cases in by.items())


def discussion(results: Results, claims: list[Claim],
               agreements: dict[str, list[Agreement]]) -> tuple[list[str], list[str]]:
    """Paragraphs of the summary and of the discussion, every statement computed from the results."""
    study = results.study
    base = study.variants[0]
    paras = []

    # Failures.
    failed = [o for o in results.outcomes if o.failed]
    if failed:
        items = "; ".join(f"{LABELS[o.controller]} on {o.scenario} ({study.variant(o.variant).label}): "
                          f"{o.status_text()}" + (f" – {one_line(o.message)}" if o.message else "")
                          for o in failed)
        paras.append(f"{len(failed)} of {len(results.outcomes)} runs did not finish normally: {items}. "
                     "They are marked in every table and figure and count as worst in the rankings.")
    else:
        paras.append(f"All {len(results.outcomes)} runs finished without divergence.")

    # Claims, per variant.
    for v in study.variants:
        c = _verdict_counts(claims, v.name)
        total = sum(c.values())
        if not total:
            continue
        ids = {kind: [x.id for x in claims if x.ours.get(v.name) and x.ours[v.name].kind == kind]
               for kind in ("holds", "does not hold", "cannot be checked")}
        checked = total - c["cannot be checked"]
        if checked:
            text = (f"{v.label}: of the paper's {total} claims, {checked} could be checked: {c['holds']} hold, "
                    f"{c['partly']} hold partly and {c['does not hold']} do not hold with our numbers"
                    + (f" (holding: {', '.join(ids['holds'])}" if ids["holds"] else " (none holds fully")
                    + (f"; not holding: {', '.join(ids['does not hold'])})" if ids["does not hold"] else ")"))
        else:
            text = f"{v.label}: none of the paper's {total} claims could be checked"
        if ids["cannot be checked"]:
            text += (f"{'; ' if checked else ': '}{', '.join(ids['cannot be checked'])} cannot be checked because "
                     "runs they need are missing, diverged or failed (see the claims table)")
        paras.append(_cap(text + "."))
    paper_checked = [c for c in claims if c.paper is not None]
    weak = [c for c in paper_checked if c.paper.kind != "holds"]
    if paper_checked:
        paras.append(("The paper's own Tables 7-10 do not fully support its claims "
                      + ", ".join(f"{c.id} ({c.paper.text})" for c in weak)
                      + "; there the disagreement is with the paper's text, not only with our runs.")
                     if weak else "The paper's own Tables 7-10 support every step claim it makes.")
    summary, paras = paras, []

    # Where the extreme claims fail, who wins instead.
    instead = []
    for c in claims:
        verdict = c.ours.get(base.name)
        if verdict is not None and verdict.instead and verdict.kind != "holds":
            instead.append(f"{c.id} ({c.test}): instead {_instead_text(verdict.instead)}")
    if instead:
        paras.append(_cap(f"{base.label}, where a claim about the fastest, slowest or largest fails, the "
                          "controller it holds for: " + "; ".join(instead) + "."))
    # Overshoot slows settling: say it when it explains a settling claim.
    for sc in results.step_scenarios[:1]:
        band = 100 * study.metrics.settling_band
        slow = []
        for c in sc.controllers:
            o = results.get(base.name, sc.name, c)
            if o is None or o.failed:
                continue
            over = [a for a in AXES if o.metric(a, "overshoot_pct") > band]
            if over:
                worst = max(over, key=lambda a: o.metric(a, "overshoot_pct"))
                slow.append(f"{LABELS[c]} overshoots by up to {o.metric(worst, 'overshoot_pct'):.1f} % "
                            f"({_axes_list(over)})")
        if slow:
            paras.append("Overshoot beyond the settling band postpones settling until it has decayed, so a fast "
                         f"rise need not give a short settling time: {'; '.join(slow)} (band ±{band:g} %).")

    # Agreement with the paper's orderings.
    for v in study.variants:
        items = agreements.get(v.name, [])
        if not items:
            continue
        same = sum(a.our_best == a.paper_best for a in items)
        rhos: dict[str, list[float]] = {}
        for a in items:
            if math.isfinite(a.rho):
                rhos.setdefault(a.metric, []).append(a.rho)
        rho_text = ", ".join(f"{m.replace('_', ' ')} {np.mean(r):+.2f}" for m, r in rhos.items())
        paras.append(_cap(f"{v.label}: our best controller per axis and metric is the paper's in {same} of "
                          f"{len(items)} cases. Mean Spearman rank correlation with the paper's tables: "
                          f"{rho_text or 'undefined'} (+1 = the same order, 0 = unrelated)."))
    if results.step_scenarios and study.report.compare_to_paper:
        sc = results.step_scenarios[0]
        ctrls = list(sc.controllers)
        ours_mean = _mean_ranks_from(_step_values(results, base.name, sc), ctrls)
        paper_mean = _mean_ranks_from(_paper_values(ctrls, step_axes(sc.reference)), ctrls)
        shifts = sorted(ctrls, key=lambda c: -abs(ours_mean[c] - paper_mean[c]))
        paras.append(_cap(
            f"{base.label}, mean rank over the step metrics, ours against the paper's tables: "
            + ", ".join(f"{LABELS[c]} {ours_mean[c]:.2f} vs {paper_mean[c]:.2f}" for c in shifts)
            + f" (largest shift first: {LABELS[shifts[0]]} "
              f"{'better' if ours_mean[shifts[0]] < paper_mean[shifts[0]] else 'worse'} with us)."))

    # Overall ranking.
    mean = ranking(results, base.name).mean_rank()
    order = sorted(mean, key=lambda c: mean[c])
    paras.append(_cap(f"{base.label}, over every metric (step, tracking, effort), the mean ranks are "
                      + ", ".join(f"{LABELS[c]} {mean[c]:.2f}" for c in order) + "."))

    # Actuator limits and the variants.
    for other in study.variants[1:]:
        limited = [(o.metric("x", "limited_time_pct"), o) for o in results.outcomes
                   if o.variant == other.name and not o.failed]
        limited = [(p, o) for p, o in limited if math.isfinite(p)]
        hit = [(p, o) for p, o in limited if p > 0]
        if limited:
            if hit:
                p, o = max(hit, key=lambda x: x[0])
                text = (f"{_cap(other.label)}: the applied inputs differ from the commanded ones in {len(hit)} of "
                        f"{len(limited)} runs, at most {p:.2g} % of the time ({LABELS[o.controller]} on "
                        f"{o.scenario})")
            else:
                text = (f"{_cap(other.label)}: no run ever asked for more than the rotors can give (the applied "
                        "inputs equal the commanded ones throughout)")
            changes = _variant_changes(results, base, other)
            if changes:
                text += (f". Largest changes against {base.label}: " + "; ".join(t for _, t in changes[:6])
                         + (f" (and {len(changes) - 6} smaller)" if len(changes) > 6 else "") + ".")
            else:
                text += (f"; no settling time moves by more than 0.05 s and no RMS tracking error by more than "
                         f"10 % against {base.label}.")
            paras.append(text)

    # Chattering.
    ratios = []
    for sc in study.scenarios:
        a, b = results.get(base.name, sc.name, "smc"), results.get(base.name, sc.name, "msmc")
        if a and b and not a.failed and not b.failed:
            ca, cb = a.metric("x", "chattering_N_per_s"), b.metric("x", "chattering_N_per_s")
            ea, eb = a.metric("x", "control_effort_N2s"), b.metric("x", "control_effort_N2s")
            if cb > 0:
                ratios.append((ca / cb, ea / eb if eb > 0 else math.nan, sc.label))
    if ratios:
        lo, hi = min(r[0] for r in ratios), max(r[0] for r in ratios)
        effort = [r[1] for r in ratios if math.isfinite(r[1])]
        paras.append(f"Chattering ({base.label}): the sign-switching SMC's torques vary {lo:.3g} to {hi:.3g} times "
                     "as fast as the boundary-layer MSMC's"
                     + (f", for {min(effort):.2g} to {max(effort):.2g} times the control effort" if effort else "")
                     + " across the scenarios.")

    # Why we may differ.
    steps = sorted({f"{s.control_step * 1e3:g} ms" for s in study.scenarios})
    step_refs = [s for s in results.step_scenarios]
    amps = "; ".join(", ".join(f"{a} = {s.reference.get(a, 0):g}" for a in AXES) for s in step_refs[:1])
    paras.append(
        "Why our numbers can differ from the paper's: it gives no gains, Q/R weights, poles, sliding-surface "
        "constants, step amplitudes or trajectories, and no solver settings. We used the gains printed under "
        f"Setup, the LQR designed on the FMU's own hover linearisation, torque inputs (the paper's U2, U3 are force "
        f"differences), the corrected equations of the notes, a control step of {', '.join(steps)}"
        + (f" and steps of {amps} (m, rad) from hover" if amps else "")
        + ". Its 0.50 % overshoot cells look like placeholders, so overshoot orderings carry little information; "
          "the qualitative claims are the fairer comparison.")
    return summary, paras


def _variant_changes(results: Results, base, other) -> list[tuple[float, str]]:
    """Differences between two variants worth a sentence, largest first."""
    changes = []
    for sc in results.study.scenarios:
        for c in sc.controllers:
            a, b = results.get(base.name, sc.name, c), results.get(other.name, sc.name, c)
            if a is None or b is None:
                continue
            if a.failed != b.failed:
                changes.append((math.inf, f"{LABELS[c]} on {sc.label}: {a.status_text()} → {b.status_text()}"))
                continue
            if a.failed:
                continue
            if sc.is_step:
                for axis in AXES:
                    x, y = a.metric(axis, "settling_time_s"), b.metric(axis, "settling_time_s")
                    if math.isfinite(x) and math.isfinite(y) and abs(y - x) > 0.05:
                        changes.append((abs(y - x), f"{LABELS[c]} {_axes_list([axis])} settling {x:.2f} → {y:.2f} s"))
                    elif math.isfinite(x) != math.isfinite(y):
                        changes.append((math.inf, f"{LABELS[c]} {_axes_list([axis])} settling {fmt(x)} → {fmt(y)} s"))
            else:
                x, y = a.metric("position", "rms_error"), b.metric("position", "rms_error")
                if math.isfinite(x) and math.isfinite(y) and abs(y - x) > 0.1 * max(x, 1e-9):
                    changes.append((abs(y - x) * 10, f"{LABELS[c]} {sc.label} RMS error {x:.3g} → {y:.3g} m"))
    changes.sort(key=lambda p: -p[0])
    return changes
