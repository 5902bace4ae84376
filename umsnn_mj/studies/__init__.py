"""Studies at scale: sweeps over gains, baselines, ablations and model error.

A TOML spec (:mod:`umsnn_mj.studies.spec`, schema in its docstring) names the
rollouts; :func:`run_sweep` runs them on the local cores or a Ray cluster into a
resumable results folder; :func:`summarize` draws and tabulates them.
"""

from umsnn_mj.studies.spec import Spec, expand, load_spec, parse_spec
from umsnn_mj.studies.sweep import (
    SweepError,
    bench_sweep,
    consolidate,
    result_rows,
    run_sweep,
    summarize_cli,
    sweep_cli,
)


def summarize(out, **kw):
    """Plots and summary.md of a sweep folder; returns the files written (see summary.py)."""
    from umsnn_mj.studies.summary import summarize as _summarize

    return _summarize(out, **kw)


__all__ = [
    "Spec",
    "SweepError",
    "bench_sweep",
    "consolidate",
    "expand",
    "load_spec",
    "parse_spec",
    "result_rows",
    "run_sweep",
    "summarize",
    "summarize_cli",
    "sweep_cli",
]
