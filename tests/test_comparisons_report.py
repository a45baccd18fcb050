"""The comparison report on shortened studies: files, tables, figures, metrics, failures, parallel runs."""
import base64
import csv
import html.parser
import math
from pathlib import Path

import numpy as np
import pytest
from fmpy.util import read_csv

from comparisons import config, runner
from comparisons.cli import main
from comparisons.report import metrics_rows, run_study, METRICS_HEADER
from comparisons.analysis import Results
from comparisons.paper import LABELS
from comparisons.metrics import METRIC_COLUMNS

SHORT = """
[study]
name = "short"
control_step = 0.002

[metrics]
transient = 1.0
steady_state_window = 0.5

[report]
chatter_window = [1.0, 1.5]
dpi = 50

[variants.ideal]
label = "ideal actuators"
plant = { saturate = false }

[variants.saturated]
label = "rotor saturation"
plant = { saturate = true }

[scenarios.step]
duration = 4.0
reference = { kind = "step", x = 1.0, y = 1.0, z = 1.0, psi = 0.5 }

[scenarios.helix]
duration = 3.0
reference = { kind = "helix", radius = 0.5, omega = 1.0 }
"""

DIVERGING = """
[study]
name = "diverging"
control_step = 0.002

[report]
dpi = 50

[gains.pid]
kp_phi = 200.0          # absurd roll gain: the PID run diverges within half a second

[scenarios.step]
duration = 3.0
reference = { kind = "step", x = 1.0, y = 1.0, z = 1.0, psi = 0.5 }

[scenarios.helix]
duration = 2.0
reference = { kind = "helix", radius = 0.5, omega = 1.0 }
"""

N_FIGURES_SHORT = 2 * (4 + 1 + 6 + 1 + 1)   # per variant: 4 step overlays, error overlay, 6 tracking, chattering, ranking


def _write(tmp: Path, name: str, text: str) -> Path:
    path = tmp / f"{name}.toml"
    path.write_text(text)
    return path


@pytest.fixture(scope="module")
def short(tmp_path_factory):
    tmp = tmp_path_factory.mktemp("short")
    path = _write(tmp, "short", SHORT)
    out = tmp / "out"
    assert main(["run", str(path), "--out", str(out), "--jobs", "2", "--quiet"]) == 0
    return config.load(path), out


def _csv_rows(path: Path) -> list[dict]:
    with path.open(newline="") as f:
        return list(csv.DictReader(f))


class _Parser(html.parser.HTMLParser):
    def __init__(self):
        super().__init__()
        self.images, self.tables, self._table, self._row, self._cell = [], [], None, None, None

    def handle_starttag(self, tag, attrs):
        if tag == "img":
            self.images.append(dict(attrs).get("src", ""))
        elif tag == "table":
            self._table = {"caption": "", "rows": []}
        elif tag == "tr" and self._table is not None:
            self._row = []
        elif tag in ("td", "th", "caption") and self._table is not None:
            self._cell = ""

    def handle_data(self, data):
        if self._cell is not None:
            self._cell += data

    def handle_endtag(self, tag):
        if tag == "caption" and self._table is not None:
            self._table["caption"], self._cell = self._cell, None
        elif tag in ("td", "th") and self._row is not None:
            self._row.append(self._cell)
            self._cell = None
        elif tag == "tr" and self._row is not None:
            self._table["rows"].append(self._row)
            self._row = None
        elif tag == "table":
            self.tables.append(self._table)
            self._table = None


def _parse_html(path: Path) -> _Parser:
    p = _Parser()
    p.feed(path.read_text(encoding="utf-8"))
    return p


def test_every_file_is_written(short):
    study, out = short
    for name in ("index.html", "report.md", "metrics.csv", "runs.csv", "scenario.toml"):
        assert (out / name).is_file() and (out / name).stat().st_size > 0, name
    jobs = study.jobs()
    assert len(jobs) == 24
    for job in jobs:
        assert (out / "runs" / f"{job.file_stem}.csv").is_file()
        assert (out / "runs" / f"{job.file_stem}.csv.json").is_file()
    assert len(list((out / "figures").glob("*.png"))) == N_FIGURES_SHORT
    runs = _csv_rows(out / "runs.csv")
    assert len(runs) == 24 and {r["status"] for r in runs} == {"ok"}


def test_every_table_has_all_six_controllers(short):
    study, out = short
    rows = _csv_rows(out / "metrics.csv")
    assert tuple(rows[0]) == METRICS_HEADER
    for variant in ("ideal", "saturated"):
        for scenario, axes in (("step", {"x", "y", "z", "psi"}), ("helix", {"x", "y", "z", "psi", "position"})):
            sel = [r for r in rows if r["variant"] == variant and r["scenario"] == scenario]
            assert {r["controller"] for r in sel} == set(LABELS)
            assert {r["axis"] for r in sel} == axes
    parsed = _parse_html(out / "index.html")
    step_tables = [t for t in parsed.tables if "step response" in t["caption"]]
    assert len(step_tables) == 2 * 4                 # 4 axes x 2 variants, the paper's Tables 7-10 layout
    for t in step_tables:
        header, *body = t["rows"]
        assert header[1:] == list(LABELS.values())
        assert [r[0] for r in body[:3]] == ["Rise time (s)", "Overshoot (%)", "Settling time (s)"]
        assert all("(paper " in cell for r in body[:3] for cell in r[1:])
    tracking = [t for t in parsed.tables if t["caption"].startswith("Tracking")]
    assert len(tracking) == 2
    for t in tracking:
        assert [r[0] for r in t["rows"][1:]] == list(LABELS.values())
    md = (out / "report.md").read_text(encoding="utf-8")
    assert md.count("| Rise time (s) |") == 8
    assert "The paper's claims, checked" in md and "holds" in md


def test_metrics_equal_those_recomputed_from_the_time_series_csv(short):
    study, out = short
    rows = {(r["variant"], r["scenario"], r["controller"], r["axis"]): r for r in _csv_rows(out / "metrics.csv")}
    checked = 0
    for job in study.jobs():
        traj = read_csv(out / "runs" / f"{job.file_stem}.csv")
        for metric in runner.job_metrics(traj, job, study.metrics):
            row = rows[(job.variant, job.scenario.name, job.controller, metric.axis)]
            for column in METRIC_COLUMNS:
                value = metric.get(column)
                if math.isnan(value):
                    assert row[column] == "", (job.key, column)
                else:
                    assert float(row[column]) == value, (job.key, metric.axis, column)
                    checked += 1
    assert checked > 200
    # Ideal actuators apply exactly what is commanded: no time spent at a rotor limit.
    assert {float(r["limited_time_pct"]) for k, r in rows.items() if k[0] == "ideal"} == {0.0}
    # Spot check: a step test's x rise time is a plausible number of seconds.
    assert 0.1 < float(rows[("ideal", "step", "pid", "x")]["rise_time_s"]) < 3.0


def test_html_is_self_contained_with_every_figure(short):
    study, out = short
    parsed = _parse_html(out / "index.html")
    assert len(parsed.images) == N_FIGURES_SHORT
    for src in parsed.images:
        prefix = "data:image/png;base64,"
        assert src.startswith(prefix) and len(src) > len(prefix) + 100
        png = base64.b64decode(src[len(prefix):], validate=True)
        assert png[:8] == b"\x89PNG\r\n\x1a\n"
    md = (out / "report.md").read_text(encoding="utf-8")
    linked = [line.split("](")[1].rstrip(")") for line in md.splitlines() if line.startswith("![")]
    assert len(linked) == N_FIGURES_SHORT
    assert all((out / link).is_file() for link in linked)
    html_text = (out / "index.html").read_text(encoding="utf-8")
    assert 'href="#step-response"' in html_text and 'id="step-response"' in html_text   # table of contents


def test_parallel_and_serial_runs_give_identical_metrics(short):
    study, out = short
    serial = runner.run_jobs(runner.SerialExecutor(), study, None)
    rows = metrics_rows(Results(study, serial))
    from_parallel = _csv_rows(out / "metrics.csv")
    assert len(rows) == len(from_parallel)
    assert rows == from_parallel


def test_a_diverging_controller_is_marked_and_the_report_still_written(tmp_path):
    path = _write(tmp_path, "diverging", DIVERGING)
    out = tmp_path / "out"
    assert main(["run", str(path), "--out", str(out), "--jobs", "2", "--quiet"]) == 0
    runs = {r["controller"]: r for r in _csv_rows(out / "runs.csv") if r["scenario"] == "step"}
    assert runs["pid"]["status"] == "diverged" and 0.0 < float(runs["pid"]["diverged_at_s"]) < 3.0
    assert "out of bounds" in runs["pid"]["message"]
    assert all(runs[c]["status"] == "ok" for c in LABELS if c != "pid")
    rows = [r for r in _csv_rows(out / "metrics.csv") if r["controller"] == "pid" and r["scenario"] == "step"]
    assert len(rows) == 4 and all(r["status"] == "diverged" and r["rise_time_s"] == "" for r in rows)
    at = f"diverged at {float(runs['pid']['diverged_at_s']):.2f} s"
    parsed = _parse_html(out / "index.html")
    step_tables = [t for t in parsed.tables if "step response" in t["caption"]]
    assert len(step_tables) == 4
    for t in step_tables:
        pid_column = [row[1] for row in t["rows"][1:]]
        assert all(cell.startswith(at) for cell in pid_column), pid_column
    # 4 step overlays, error overlay, 6 tracking figures, SMC/MSMC inputs, ranking
    assert len(parsed.images) == 4 + 1 + 6 + 1 + 1 == len(list((out / "figures").glob("*.png")))
    assert (out / "runs" / "default__step__pid.csv").is_file()       # the truncated series is kept
    helix = next(t for t in parsed.tables if t["caption"].startswith("Tracking"))
    pid_row = next(r for r in helix["rows"] if r[0] == "PID")
    assert pid_row[1].startswith("diverged at") and pid_row[2] == "–"
    md = (out / "report.md").read_text(encoding="utf-8")
    assert at in md and "did not finish normally" in md
    assert "PID on helix, nominal" in md and "diverged at" in md.split("PID on helix, nominal")[1][:400]


class _Raising:
    """A controller that fails with a bug (not a divergence) after a few steps."""

    name = "smc"

    def reset(self, dt=None):
        self.k = 0

    def control(self, t, state, reference):
        self.k += 1
        if self.k > 10:
            raise ZeroDivisionError("deliberate failure in a test controller")
        return np.array([0.65 * 9.81, 0.0, 0.0, 0.0])


def make_raising(name, params=None, **overrides):
    """controllers.make, except that SMC is replaced by a controller that raises."""
    import controllers
    return _Raising() if name == "smc" else controllers.make(name, params, **overrides)


def test_an_exception_in_one_run_does_not_lose_the_others(tmp_path):
    study = config.parse(__import__("tomllib").loads(DIVERGING.replace("kp_phi = 200.0", "kp_phi = 1.2")),
                         str(tmp_path / "x.toml"))
    backend = runner.Backend(make_controller=f"{__name__}:make_raising")
    report = run_study(study, tmp_path / "out", jobs=1, backend=backend, echo=None)
    by = {o.controller: o for o in report.results.outcomes}
    assert by["smc"].status == "error" and "ZeroDivisionError" in by["smc"].message
    assert all(by[c].status == "ok" for c in LABELS if c != "smc")
    runs = {r["controller"]: r for r in _csv_rows(tmp_path / "out" / "runs.csv")}
    assert runs["smc"]["status"] == "error" and "deliberate failure" in runs["smc"]["message"]
    md = (tmp_path / "out" / "report.md").read_text(encoding="utf-8")
    assert "error" in md
    # the summary names the failed run, its status and the exception
    assert "SMC on step (nominal): error – ZeroDivisionError: deliberate failure" in md
