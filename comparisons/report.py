"""Running a study and writing its report.

:func:`run_study` runs every job (over a process pool), draws the figures (on
the same pool), builds one document and writes it twice, as a self-contained
``index.html`` (figures embedded as base64 PNG) and as ``report.md`` with the
PNGs beside it in ``figures/``, plus ``metrics.csv`` (one row per run and axis),
``runs.csv`` (one row per run: status, wall time, time-series file) and the time
series of every run in ``runs/`` (``SimulationResult.to_csv``: readable by
``fmpy.util.read_csv``; run information in the ``.json`` beside each CSV).
"""
from __future__ import annotations

import base64
import csv
import html
import math
import re
import shutil
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Callable

import numpy as np

from . import analysis as an
from . import figures as fg
from .config import Study, ScenarioSpec, fmu_parameters
from .metrics import AXES, AXIS_UNITS, METRIC_COLUMNS, step_axes
from .paper import LABELS, FIGURE_NUMBERS, TRACKING_FIGURES
from .runner import Backend, RunOutcome, make_executor, run_jobs

METRICS_HEADER = ("variant", "scenario", "kind", "controller", "label", "axis", "status", "diverged_at_s",
                  "rise_time_s", "overshoot_pct", "settling_time_s", "error_unit", "steady_state_error",
                  "rms_error", "peak_error", "control_effort_N2s", "chattering_N_per_s", "limited_time_pct")
"""Columns of metrics.csv. ``error_unit`` (m, or rad for psi) is the unit of the three error columns."""
RUNS_HEADER = ("variant", "scenario", "controller", "label", "status", "diverged_at_s", "wall_time_s",
               "samples", "csv", "message")


# -- document model ----------------------------------------------------------------------------------

@dataclass
class Heading:
    level: int
    text: str
    anchor: str = ""


@dataclass
class Para:
    text: str


@dataclass
class Pre:
    text: str


@dataclass
class Bullets:
    items: list[str]


@dataclass
class TableBlock:
    table: an.Table


@dataclass
class FigureBlock:
    name: str
    caption: str
    png: bytes = b""


@dataclass
class Document:
    title: str
    blocks: list = field(default_factory=list)

    def heading(self, level: int, text: str) -> None:
        slug = re.sub(r"[^a-z0-9]+", "-", text.lower()).strip("-") or "section"
        used = {b.anchor for b in self.blocks if isinstance(b, Heading)}
        anchor, i = slug, 2
        while anchor in used:
            anchor, i = f"{slug}-{i}", i + 1
        self.blocks.append(Heading(level, text, anchor))

    def add(self, block) -> None:
        self.blocks.append(block)

    @property
    def figures(self) -> list[FigureBlock]:
        return [b for b in self.blocks if isinstance(b, FigureBlock)]


# -- rendering ------------------------------------------------------------------------------------------

CSS = """
body { font-family: -apple-system, "Segoe UI", Helvetica, Arial, sans-serif; margin: 0 auto; max-width: 1200px;
       padding: 1em 2em 4em; color: #222; line-height: 1.45; }
h1 { border-bottom: 2px solid #444; padding-bottom: .2em; }
h2 { border-bottom: 1px solid #bbb; padding-bottom: .15em; margin-top: 2em; }
h3 { margin-top: 1.6em; }
table { border-collapse: collapse; margin: .6em 0 .3em; font-size: 0.88em; }
th, td { border: 1px solid #ccc; padding: .25em .55em; text-align: left; vertical-align: top; }
th { background: #eef1f5; }
tr:nth-child(even) td { background: #fafafa; }
td.bad { background: #fde2e1 !important; color: #8a1010; }
td.err { background: #fff0d6 !important; color: #7a4b00; }
caption { caption-side: top; text-align: left; font-weight: 600; padding: .3em 0; }
p.note { font-size: 0.85em; color: #555; margin-top: 0; }
figure { margin: 1em 0 1.6em; }
figure img { max-width: 100%; border: 1px solid #ddd; }
figcaption { font-size: 0.9em; color: #444; margin-top: .3em; }
pre { background: #f5f5f5; padding: .6em .8em; overflow-x: auto; font-size: 0.85em; }
nav.toc { background: #f7f7f9; border: 1px solid #ddd; padding: .5em 1.5em; display: inline-block; }
nav.toc ul { padding-left: 1.2em; margin: .2em 0; }
"""


def _cell_class(text: str) -> str:
    if text.startswith("diverged"):
        return ' class="bad"'
    if text.startswith("error") or text.startswith("not settled") or text.startswith("not reached"):
        return ' class="err"'
    return ""


def _toc(doc: Document) -> list[tuple[int, str, str]]:
    return [(b.level, b.text, b.anchor) for b in doc.blocks if isinstance(b, Heading) and b.level in (2, 3)]


def _html_toc(doc: Document) -> str:
    """Nested list of the level-2 and level-3 headings."""
    e = html.escape
    parts, sub_open, item_open = ['<nav class="toc"><strong>Contents</strong><ul>'], False, False
    for level, text, anchor in _toc(doc):
        link = f'<a href="#{anchor}">{e(text)}</a>'
        if level == 2:
            if sub_open:
                parts.append("</ul>")
                sub_open = False
            if item_open:
                parts.append("</li>")
            parts.append(f"<li>{link}")
            item_open = True
        else:
            if not sub_open:
                parts.append("<ul>")
                sub_open = True
            parts.append(f"<li>{link}</li>")
    if sub_open:
        parts.append("</ul>")
    if item_open:
        parts.append("</li>")
    parts.append("</ul></nav>")
    return "\n".join(parts)


def to_html(doc: Document) -> str:
    """The document as one self-contained HTML page (figures as base64 PNG data URIs)."""
    e = html.escape
    out = ["<!DOCTYPE html>", '<html lang="en"><head><meta charset="utf-8">',
           '<meta name="viewport" content="width=device-width, initial-scale=1">',
           f"<title>{e(doc.title)}</title>", f"<style>{CSS}</style></head><body>", f"<h1>{e(doc.title)}</h1>"]
    toc_done = False
    for b in doc.blocks:
        if isinstance(b, Heading):
            if not toc_done and b.level == 2:
                out.append(_html_toc(doc))
                toc_done = True
            out.append(f'<h{b.level} id="{b.anchor}">{e(b.text)}</h{b.level}>')
        elif isinstance(b, Para):
            out.append(f"<p>{e(b.text)}</p>")
        elif isinstance(b, Pre):
            out.append(f"<pre>{e(b.text)}</pre>")
        elif isinstance(b, Bullets):
            out.append("<ul>" + "".join(f"<li>{e(i)}</li>" for i in b.items) + "</ul>")
        elif isinstance(b, TableBlock):
            t = b.table
            out.append("<table>")
            if t.title:
                out.append(f"<caption>{e(t.title)}</caption>")
            out.append("<thead><tr>" + "".join(f"<th>{e(h)}</th>" for h in t.header) + "</tr></thead><tbody>")
            for row in t.rows:
                cells = [f"<th>{e(row[0])}</th>"] + [f"<td{_cell_class(c)}>{e(c)}</td>" for c in row[1:]]
                out.append("<tr>" + "".join(cells) + "</tr>")
            out.append("</tbody></table>")
            if t.note:
                out.append(f'<p class="note">{e(t.note)}</p>')
        elif isinstance(b, FigureBlock):
            data = base64.b64encode(b.png).decode("ascii")
            out.append(f'<figure id="fig-{e(b.name)}"><img alt="{e(b.caption)}" src="data:image/png;base64,{data}">'
                       f"<figcaption>{e(b.caption)}</figcaption></figure>")
    out.append("</body></html>")
    return "\n".join(out)


def _md_cell(text: str) -> str:
    return text.replace("|", "\\|").replace("\n", " ")


def to_markdown(doc: Document, figure_dir: str = "figures") -> str:
    """The document as Markdown; figures link to ``figure_dir/<name>.png``."""
    out = [f"# {doc.title}", ""]
    toc_done = False
    for b in doc.blocks:
        if isinstance(b, Heading):
            if not toc_done and b.level == 2:
                out.append("**Contents**")
                out.append("")
                for lv, text, anchor in _toc(doc):
                    out.append(f"{'  ' * (lv - 2)}- [{text}](#{anchor})")
                out.append("")
                toc_done = True
            out.append(f'<a id="{b.anchor}"></a>')
            out.append("")
            out.append(f"{'#' * b.level} {b.text}")
        elif isinstance(b, Para):
            out.append(b.text)
        elif isinstance(b, Pre):
            out.append("```")
            out.append(b.text)
            out.append("```")
        elif isinstance(b, Bullets):
            out.extend(f"- {i}" for i in b.items)
        elif isinstance(b, TableBlock):
            t = b.table
            if t.title:
                out.append(f"**{t.title}**")
                out.append("")
            out.append("| " + " | ".join(_md_cell(h) for h in t.header) + " |")
            out.append("|" + "|".join("---" for _ in t.header) + "|")
            for row in t.rows:
                out.append("| " + " | ".join(_md_cell(c) for c in row) + " |")
            if t.note:
                out.append("")
                out.append(f"*{t.note}*")
        elif isinstance(b, FigureBlock):
            out.append(f"![{b.caption}]({figure_dir}/{b.name}.png)")
            out.append("")
            out.append(f"*{b.caption}*")
        out.append("")
    return "\n".join(out)


def to_text(table: an.Table, max_width: int = 38) -> str:
    """A table as fixed-width text for the terminal (long cells cut)."""
    def cut(s: str) -> str:
        return s if len(s) <= max_width else s[: max_width - 1] + "…"
    rows = [[cut(c) for c in table.header]] + [[cut(c) for c in r] for r in table.rows]
    widths = [max(len(r[i]) for r in rows) for i in range(len(table.header))]
    lines = [table.title] if table.title else []
    for k, r in enumerate(rows):
        lines.append("  ".join(c.ljust(w) for c, w in zip(r, widths)).rstrip())
        if k == 0:
            lines.append("  ".join("-" * w for w in widths))
    return "\n".join(lines)


# -- figures plan ------------------------------------------------------------------------------------------

def _run_data(o: RunOutcome, *signals: str) -> dict:
    d = {"name": o.controller, "label": LABELS[o.controller], "status": o.status, "diverged_at": o.diverged_at}
    if o.series:
        d.update({s: o.series[s] for s in signals})
    else:
        d["time"] = None
    return d


def chatter_scenario(results: an.Results) -> ScenarioSpec | None:
    study = results.study
    name = study.report.chatter_scenario
    if name is not None:
        return next(s for s in study.scenarios if s.name == name)
    tracking = results.tracking_scenarios
    candidates = tracking or list(study.scenarios)
    for s in candidates:
        if {"smc", "msmc"} & set(s.controllers):
            return s
    return None


def chatter_window(results: an.Results, sc: ScenarioSpec) -> tuple[float, float]:
    w = results.study.report.chatter_window
    if w is not None:
        return (min(w[0], sc.duration), min(w[1], sc.duration))
    start = min(results.study.metrics.transient, 0.5 * sc.duration)
    return (start, min(start + 0.5, sc.duration))


def plan(results: an.Results) -> tuple[Document, list[tuple[FigureBlock, tuple[str, dict]]]]:
    """The document, with figure blocks still empty, and the figure tasks that fill them."""
    study = results.study
    dpi = study.report.dpi
    doc = Document(study.title)
    tasks: list[tuple[FigureBlock, tuple[str, dict]]] = []

    def figure(name: str, caption: str, task: tuple[str, dict]) -> None:
        block = FigureBlock(name, caption)
        doc.add(block)
        tasks.append((block, task))

    compare = study.report.compare_to_paper
    claims = an.check_step_claims(results) + an.check_tracking_claims(results) if compare else []
    agreements = {v.name: [a for sc in results.step_scenarios[:1] for a in an.agreement(results, v.name, sc)]
                  for v in study.variants} if compare else {}
    summary, paras = an.discussion(results, claims, agreements)

    n_runs = len(results.outcomes)
    n_bad = sum(o.failed for o in results.outcomes)
    intro = (f"{study.description} " if study.description else "") + (
        f"{n_runs} runs: {len(study.variants)} variant(s) × {len(study.scenarios)} scenario(s) × up to "
        f"{len(study.controllers)} controllers; {n_runs - n_bad} finished, {n_bad} diverged or failed. "
        f"Scenario file: {Path(study.source).name}.")
    doc.add(Para(intro))

    # 1. Summary
    doc.heading(2, "Summary")
    for p in summary:
        doc.add(Para(p))

    # 2. Setup
    doc.heading(2, "Setup")
    _setup(doc, results)

    # 3. Runs
    doc.heading(2, "Runs")
    doc.add(TableBlock(an.status_table(results)))

    # 4. Step response
    if results.step_scenarios:
        doc.heading(2, "Step response")
        for v in study.variants:
            for sc in results.step_scenarios:
                doc.heading(3, f"{sc.label}, {v.label}")
                runs = results.runs(v.name, sc)
                for table, axis in zip(an.step_tables(results, v.name, sc), step_axes(sc.reference)):
                    doc.add(TableBlock(table))
                    ref = max((o for o in runs if o.series), key=lambda o: o.series["time"].size, default=None)
                    reference = None if ref is None else {
                        "time": ref.series["time"], "y": ref.series[f"{axis}_ref"],
                        "y_initial": float(ref.series[axis][0])}
                    fig_no = f" (the paper's Figure {FIGURE_NUMBERS[axis]})" if study.report.compare_to_paper else ""
                    figure(f"{v.name}-{sc.name}-{axis}",
                           f"{an.AXIS_LABELS[axis]} step response of every controller, {sc.label}, {v.label}{fig_no}"
                           + (", ψ in degrees" if axis == "psi" else "") + ".",
                           ("step_overlay", {"axis": axis, "reference": reference,
                                             "runs": [{**_run_data(o, "time"), "y": o.series.get(axis)}
                                                      for o in runs],
                                             "band": study.metrics.settling_band,
                                             "t_max": _step_window(runs, axis, sc.duration),
                                             "title": f"{an.AXIS_LABELS[axis]}: {sc.label}, {v.label}",
                                             "dpi": dpi}))

    # 5. Tracking
    if results.tracking_scenarios:
        doc.heading(2, "Trajectory tracking")
        signals = ("time", "x", "y", "z", "x_ref", "y_ref", "z_ref")
        for v in study.variants:
            for sc in results.tracking_scenarios:
                doc.heading(3, f"{sc.label}, {v.label}")
                doc.add(TableBlock(an.tracking_table(results, v.name, sc)))
                runs = results.runs(v.name, sc)
                figure(f"{v.name}-{sc.name}-errors",
                       f"Position error norm of every controller, {sc.label}, {v.label} (log scale).",
                       ("error_overlay", {"runs": [_run_data(o, *signals) for o in runs],
                                          "title": f"{sc.label}, {v.label}", "transient": study.metrics.transient,
                                          "dpi": dpi}))
                for o in runs:
                    fig_no = (f" (the paper's Figure {TRACKING_FIGURES[o.controller]})"
                              if study.report.compare_to_paper else "")
                    figure(f"{v.name}-{sc.name}-{o.controller}",
                           f"{LABELS[o.controller]} on {sc.label}, {v.label}: path and reference in 3-D and from "
                           f"above, position error over time{fig_no}; {o.status_text()}.",
                           ("tracking_run", {"run": _run_data(o, *signals),
                                             "title": f"{LABELS[o.controller]}: {sc.label}, {v.label} "
                                                      f"({o.status_text()})",
                                             "transient": study.metrics.transient, "dpi": dpi}))

    # 6. Chattering
    csc = chatter_scenario(results)
    if csc is not None:
        doc.heading(2, "Chattering: SMC and MSMC")
        window = chatter_window(results, csc)
        rows = []
        for v in study.variants:
            for sc in study.scenarios:
                cells = [f"{sc.label}, {v.label}"]
                for c in ("smc", "msmc"):
                    o = results.get(v.name, sc.name, c)
                    cells.append("not run" if o is None else o.status_text() if o.failed
                                 else an.fmt_sig(o.metric("x", "chattering_N_per_s")))
                rows.append(cells)
        doc.add(TableBlock(an.Table("Chattering index (N/s)", ["Run", "SMC", "MSMC"], rows,
                                    note="Total variation of the commanded roll and pitch torques, as thrust "
                                         "differences, per second of run (definition in Setup).")))
        for v in study.variants:
            runs = [o for c in ("smc", "msmc") if (o := results.get(v.name, csc.name, c)) is not None]
            if runs:
                figure(f"{v.name}-{csc.name}-chattering",
                       f"Roll and pitch torques U2, U3 of SMC (sign switching) and MSMC (boundary layer), "
                       f"{csc.label}, {v.label}: whole run and {window[0]:g}-{window[1]:g} s.",
                       ("chattering", {"runs": [_run_data(o, "time", "U2", "U3") for o in runs],
                                       "window": window, "title": f"{csc.label}, {v.label}", "dpi": dpi}))

    # 7. Rankings
    doc.heading(2, "Rankings")
    for v in study.variants:
        r = an.ranking(results, v.name)
        doc.heading(3, f"Rankings, {v.label}")
        doc.add(TableBlock(an.ranking_table(r, f"Controllers ranked per metric, {v.label}")))
        if len(r.metrics):
            figure(f"{v.name}-ranking", f"Rank of every controller on every metric, {v.label} (1 = best).",
                   ("ranking", {"matrix": r.ranks, "metrics": r.metrics,
                                "labels": [LABELS[c] for c in r.controllers],
                                "title": f"Ranks, {v.label}", "dpi": dpi}))

    # 8. Paper
    if claims:
        doc.heading(2, "Comparison with the paper")
        for v in study.variants:
            if agreements.get(v.name):
                doc.add(TableBlock(an.agreement_table(agreements[v.name],
                                                      f"Best controller and rank correlation per axis and "
                                                      f"metric, {v.label}")))
        doc.add(TableBlock(an.claims_table(claims, results, with_paper=True)))

    # 9. Discussion
    doc.heading(2, "Discussion")
    for p in paras:
        doc.add(Para(p))

    # 10. Files
    doc.heading(2, "Files")
    doc.add(Bullets(["metrics.csv: one row per run and axis (columns in comparisons/README.md)",
                     "runs.csv: one row per run: status, divergence time, wall time, time-series file, message",
                     "runs/*.csv: every run's time series (fmpy.util.read_csv), runs/*.csv.json: run information",
                     "figures/*.png: the figures of this page", "scenario.toml: the scenario file of this study"]))
    return doc, tasks


def _step_window(runs: list[RunOutcome], axis: str, duration: float) -> float:
    """Time axis of a step overlay: long enough to see every run settle (or diverge), at most the run."""
    ends = [o.metric(axis, "settling_time_s") for o in runs] + [o.diverged_at or 0.0 for o in runs]
    ends = [e for e in ends if e is not None and math.isfinite(e)]
    unsettled = any(not o.failed and not math.isfinite(o.metric(axis, "settling_time_s")) for o in runs)
    if unsettled or not ends:
        return duration
    return min(duration, max(2.0, 1.5 * max(ends) + 0.5))


def _setup(doc: Document, results: an.Results) -> None:
    study = results.study
    params = fmu_parameters()
    doc.heading(3, "Plant")
    header = ["Parameter", "unit", "FMU default"] + [v.label for v in study.variants]
    rows = []
    scenario_plant = {k for sc in study.scenarios for k in sc.plant}
    for name, spec in params.items():
        row = [name, spec.get("unit") or "", _value(spec["start"])]
        for v in study.variants:
            value = {**study.plant, **v.plant}.get(name, spec["start"])
            row.append(_value(value) + (" (scenario overrides)" if name in scenario_plant else ""))
        rows.append(row)
    doc.add(TableBlock(an.Table("FMU parameters used", header, rows,
                                note="Ideal actuators: saturate = false (the paper's setting); saturated: each "
                                     "Omega_i^2 clipped to [0, Omega_max^2]. Controllers are designed for the "
                                     "plant's m, l, I, Jr, b, d, g unless a [model] table says otherwise.")))
    doc.heading(3, "Scenarios")
    rows = []
    for sc in study.scenarios:
        ref = ", ".join(f"{k} = {_value(v)}" + (f" ({math.degrees(v):.3g}°)" if k == "psi" and v else "")
                        for k, v in sc.reference.items() if k != "kind")
        rows.append([sc.label, sc.kind + (f" ({ref})" if ref else ""), f"{sc.duration:g} s",
                     f"{sc.control_step * 1e3:g} ms",
                     "; ".join(d.describe() for d in sc.disturbances) or "none",
                     ", ".join(f"{k} = {v:g}" for k, v in sc.initial_state.items()) or "at rest at the origin",
                     "; ".join(f"{what} " + ", ".join(f"{k} = {_value(v)}" for k, v in table.items())
                               for what, table in (("plant", sc.plant), ("model", sc.model)) if table) or "none",
                     ", ".join(LABELS[c] for c in sc.controllers)])
    doc.add(TableBlock(an.Table("Scenarios", ["Scenario", "reference (SI: m, rad, s)", "duration", "control step",
                                              "disturbances", "initial state", "overrides", "controllers"], rows,
                                note="Overrides: FMU parameters (plant) and the parameters the controllers assume "
                                     "(model) that the scenario changes.")))
    doc.heading(3, "Controllers and gains")
    doc.add(Para("Each controller's gains as used (its defaults from the controllers package, then this study's "
                 "overrides). Torques are in N m, so gains acting on U2-U4 are not comparable with the paper's "
                 "force-difference inputs. The LQR is designed on the FMU's own hover linearisation "
                 "(pysim.linearize); its gain matrix K is printed."))
    for c in study.controllers:
        seen: dict[str, list[str]] = {}
        matrices: dict[str, list] = {}
        for o in results.outcomes:
            if o.controller != c or not o.gains:
                continue
            text = "\n".join(f"{k} = {_value(v)}" for k, v in o.gains.items())
            seen.setdefault(text, []).append(f"{o.variant}/{o.scenario}")
            if o.gain_matrix is not None:
                matrices.setdefault(text, o.gain_matrix)
        if not seen:
            doc.add(Para(f"{LABELS[c]}: no run built this controller (see Runs)."))
            continue
        for text, where in seen.items():
            scope = "" if len(seen) == 1 else f" (runs {', '.join(where)})"
            block = f"{LABELS[c]}{scope}\n{_columns(text.splitlines())}"
            if text in matrices:
                K = np.asarray(matrices[text])
                block += "\nK =\n" + np.array2string(K, precision=4, suppress_small=True, max_line_width=160)
            doc.add(Pre(block))
    doc.heading(3, "Metrics")
    m = study.metrics
    diffs = [o.step_info_diffs for o in results.outcomes if o.step_info_diffs]
    check = ""
    if diffs:
        check = (" Cross-check against python-control's step_info on the same runs: largest difference "
                 f"{max(d['rise_time'] for d in diffs) * 1e3:.2f} ms in rise time, "
                 f"{max(d['settling_time'] for d in diffs) * 1e3:.2f} ms in settling time, "
                 f"{max(d['overshoot'] for d in diffs):.2g} % in overshoot (step_info works on samples, we "
                 "interpolate; expected within one control step).")
    doc.add(Bullets([
        f"Rise time: from {100 * m.rise_limits[0]:g} % to {100 * m.rise_limits[1]:g} % of the commanded change, "
        "crossings interpolated between samples.",
        "Overshoot: 100 (peak − y_final) / |y_final − y_initial| %, 0 if none, sign-aware; y_final is the "
        "commanded value.",
        f"Settling time: last time |y − y_final| leaves {100 * m.settling_band:g} % of the step, from the step time; "
        "\"not settled\" if still outside at the end of the run.",
        f"Steady-state error: |y_final − mean(y)| over the last {m.steady_state_window:g} s.",
        f"Tracking: RMS and peak of the position error norm (and per axis) after the first {m.transient:g} s.",
        "Control effort: ∫ (U1 − m g)² + (U2/l)² + (U3/l)² + (U4 b/d)² dt [N² s] of the applied inputs (each "
        "input as the rotor-thrust difference that makes it).",
        "Chattering index: Σ(|ΔU2| + |ΔU3|)/l per second of run [N/s] of the commanded torques.",
        "Limited time: share of the run [%] in which the applied inputs differ from the commanded ones "
        "(rotor saturation or a rotor fault).",
        "Angles are in radians in every file; tables and figures show degrees.",
    ]))
    if check:
        doc.add(Para(check.strip()))


def _columns(items: list[str], width: int = 110) -> str:
    """``name = value`` items laid out in aligned columns, as many per line as fit in ``width``."""
    cell = max(len(i) for i in items) + 3
    per_line = max(1, width // cell)
    lines = ["".join(i.ljust(cell) for i in items[k:k + per_line]).rstrip() for k in range(0, len(items), per_line)]
    return "\n".join(lines)


def _value(v) -> str:
    if isinstance(v, bool):
        return "true" if v else "false"
    if isinstance(v, float):
        return f"{v:g}"
    if isinstance(v, (tuple, list)):
        return "[" + ", ".join(_value(x) for x in v) + "]"
    return str(v)


# -- files ---------------------------------------------------------------------------------------------

def _num(v) -> str:
    """A float for CSV: shortest round-trip repr, empty for NaN/None."""
    if v is None:
        return ""
    v = float(v)
    return repr(v) if math.isfinite(v) else ""


def metrics_rows(results: an.Results) -> list[dict]:
    """The rows of metrics.csv (one per run and axis), as dicts of strings."""
    rows = []
    for o in results.outcomes:
        sc = next(s for s in results.study.scenarios if s.name == o.scenario)
        axes = AXES if sc.is_step else AXES + ("position",)
        by_axis = {r.axis: r for r in o.metrics}
        for axis in axes:
            row = {"variant": o.variant, "scenario": o.scenario, "kind": sc.kind, "controller": o.controller,
                   "label": LABELS[o.controller], "axis": axis, "status": o.status,
                   "diverged_at_s": _num(o.diverged_at), "error_unit": AXIS_UNITS[axis]}
            metric = by_axis.get(axis)
            for col in METRIC_COLUMNS:
                row[col] = _num(metric.get(col)) if metric is not None and not o.failed else ""
            rows.append(row)
    return rows


def write_csv(path: Path, header: tuple[str, ...], rows: list[dict]) -> None:
    with path.open("w", newline="", encoding="utf-8") as f:
        w = csv.DictWriter(f, fieldnames=header)
        w.writeheader()
        w.writerows(rows)


def write_report(results: an.Results, doc: Document, out: Path) -> dict[str, Path]:
    """Write index.html, report.md, figures/, metrics.csv, runs.csv and the scenario file."""
    out.mkdir(parents=True, exist_ok=True)
    fig_dir = out / "figures"
    if fig_dir.exists():
        for old in fig_dir.glob("*.png"):
            old.unlink()
    fig_dir.mkdir(exist_ok=True)
    for block in doc.figures:
        (fig_dir / f"{block.name}.png").write_bytes(block.png)
    paths = {"html": out / "index.html", "markdown": out / "report.md", "metrics": out / "metrics.csv",
             "runs": out / "runs.csv", "figures": fig_dir}
    paths["html"].write_text(to_html(doc), encoding="utf-8")
    paths["markdown"].write_text(to_markdown(doc), encoding="utf-8")
    write_csv(paths["metrics"], METRICS_HEADER, metrics_rows(results))
    write_csv(paths["runs"], RUNS_HEADER, [
        {"variant": o.variant, "scenario": o.scenario, "controller": o.controller, "label": LABELS[o.controller],
         "status": o.status, "diverged_at_s": _num(o.diverged_at), "wall_time_s": f"{o.wall_time:.3f}",
         "samples": o.samples, "csv": o.csv or "", "message": o.message} for o in results.outcomes])
    src = Path(results.study.source)
    if src.is_file():
        shutil.copyfile(src, out / "scenario.toml")
    return paths


# -- the whole study ------------------------------------------------------------------------------------

@dataclass
class StudyReport:
    """What :func:`run_study` produced."""

    results: an.Results
    document: Document
    paths: dict
    timings: dict


def _progress_line(outcome: RunOutcome, done: int, total: int) -> str:
    status = outcome.status_text()
    if outcome.status == "error":
        # one line per run: the message cut at a word boundary (whole in runs.csv and the report)
        status += f": {an.shorten(outcome.message, 110)}" if outcome.message else ""
    return (f"[{done:>{len(str(total))}}/{total}] {outcome.variant:<10} {outcome.scenario:<13} "
            f"{LABELS[outcome.controller]:<8} {status:<22} {outcome.wall_time:6.2f} s")


def run_study(study: Study, out: str | Path, jobs: int | None = None, backend: Backend = Backend(),
              echo: Callable[[str], None] | None = print) -> StudyReport:
    """Run every job of ``study``, draw the figures, write the report into ``out``.

    ``jobs``: worker processes (default: the number of CPUs; 1 = serial, in this
    process). ``echo`` prints progress (None = silent).
    """
    out = Path(out)
    runs_dir = out / "runs"
    if runs_dir.exists():
        for old in list(runs_dir.glob("*.csv")) + list(runs_dir.glob("*.csv.json")):
            old.unlink()
    runs_dir.mkdir(parents=True, exist_ok=True)
    say = echo or (lambda s: None)
    t0 = time.perf_counter()
    if backend.simulate == Backend().simulate:
        try:
            import pysim
            pysim.default_fmu()  # build the FMU once here, not in every worker at the same time
        except Exception as exc:  # every run will then fail and say why; the report is still written
            say(f"warning: the plant FMU is not available: {type(exc).__name__}: {exc}")
    executor = make_executor(jobs)
    try:
        outcomes = run_jobs(executor, study, str(out), backend,
                            progress=(lambda o, d, n: say(_progress_line(o, d, n))))
        t_runs = time.perf_counter() - t0
        results = an.Results(study, outcomes)
        doc, tasks = plan(results)
        futures = [executor.submit(fg.render, task) for _, task in tasks]
        for (block, _), future in zip(tasks, futures):
            block.png = future.result()
        t_figures = time.perf_counter() - t0 - t_runs
    finally:
        executor.shutdown()
    paths = write_report(results, doc, out)
    timings = {"runs_s": t_runs, "figures_s": t_figures, "total_s": time.perf_counter() - t0}
    return StudyReport(results, doc, paths, timings)


def summary_text(report: StudyReport) -> str:
    """Tables and verdicts for the terminal."""
    results = report.results
    study = results.study
    parts = []
    for v in study.variants:
        for sc in results.step_scenarios:
            for t in an.step_tables(results, v.name, sc):
                parts.append(to_text(t))
        for sc in results.tracking_scenarios:
            parts.append(to_text(an.tracking_table(results, v.name, sc), max_width=24))
        mean = an.ranking(results, v.name).mean_rank()
        parts.append(f"Mean rank, {v.label}: " + ", ".join(f"{LABELS[c]} {mean[c]:.2f}"
                                                          for c in sorted(mean, key=mean.get)))
    claims = an.check_step_claims(results) + an.check_tracking_claims(results)
    if claims and study.report.compare_to_paper:
        lines = ["The paper's claims:"]
        for c in claims:
            verdicts = "; ".join(f"{study.variant(k).label}: {v.text}" for k, v in c.ours.items())
            paper = f" [paper's own tables: {c.paper.text}]" if c.paper else ""
            lines.append(f"  {c.id} {c.test}: {verdicts}{paper}")
        parts.append("\n".join(lines))
    t = report.timings
    parts.append(f"Runs {t['runs_s']:.1f} s, figures {t['figures_s']:.1f} s, total {t['total_s']:.1f} s. "
                 f"Report: {report.paths['html']} and {report.paths['markdown']}")
    return "\n\n".join(parts)
