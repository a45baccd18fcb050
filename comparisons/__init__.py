"""comparisons: scripted controller comparison reports.

A study (a TOML scenario file, see ``comparisons/README.md``) lists variants,
scenarios and controllers; :func:`run_study` runs every combination over a
process pool and writes ``index.html``, ``report.md``, ``metrics.csv``,
``runs.csv`` and every run's time series. ``python -m comparisons paper``
reproduces the paper's comparison (``scenarios/paper.toml``).

Modules: :mod:`~comparisons.config` (scenario files), :mod:`~comparisons.metrics`
(step, tracking, effort metrics), :mod:`~comparisons.runner` (jobs, process pool),
:mod:`~comparisons.analysis` (tables, rankings, the paper's claims),
:mod:`~comparisons.figures` (matplotlib, Agg), :mod:`~comparisons.report`
(HTML / Markdown / CSV), :mod:`~comparisons.paper` (the paper's published numbers).
"""
from .config import ConfigError, Study, load, parse, PAPER_TOML
from .metrics import step_metrics, tracking_metrics, control_effort, MetricSettings


def run_study(*args, **kwargs):
    """Run a study and write its report (see :func:`comparisons.report.run_study`)."""
    from .report import run_study as _run
    return _run(*args, **kwargs)


__all__ = ["ConfigError", "Study", "load", "parse", "PAPER_TOML", "run_study", "step_metrics",
           "tracking_metrics", "control_effort", "MetricSettings"]
