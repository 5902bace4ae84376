"""Summaries of a sweep folder: success rate, metric distributions, heat maps, best gains.

``summarize(out)`` writes into ``<out>/summary/``:

* ``success_rate.png``: share of rollouts that did not diverge, per variant;
* ``metrics_boxplot.png``: one panel per kept metric, one box per variant, over the
  rollouts that did not diverge (the spread of a Monte-Carlo or of a grid);
* ``heatmap_<variant>.png`` (specs with a 2-D [grid]): each kept metric over the grid,
  averaged over the draws in a cell; cells with a diverged rollout are hatched;
* ``summary.md``: the same figures as tables, and the best candidates: every
  combination of variant and [grid]/[random] values, ranked by the share of its
  rollouts that did not diverge (highest first), then by the mean of the spec's
  objective over them (lowest first); with a Monte-Carlo, the worst draw is shown too.

The best candidates and the success rates are also printed.
"""

from __future__ import annotations

import contextlib
import math
from pathlib import Path

import numpy as np

from umsnn_mj.errors import ConfigError
from umsnn_mj.studies.sweep import read_manifest, result_rows

TOP = 10  # best candidates listed


def _num(v) -> float:
    if v is None or isinstance(v, bool) or not isinstance(v, (int, float)):
        return math.nan
    return float(v)


def _fmt(v) -> str:
    if isinstance(v, float):
        return "n/a" if not math.isfinite(v) else f"{v:.4g}"
    if isinstance(v, (list, tuple)):
        return "(" + ", ".join(_fmt(x) for x in v) + ")"
    return str(v)


def _label(k: str) -> str:
    return k.split(".", 1)[1] if k.startswith(("controller.", "params.", "baseline.", "sim.")) else k


def _log_scale(vals: np.ndarray) -> bool:
    v = vals[np.isfinite(vals)]
    return len(v) > 1 and np.all(v > 0) and v.max() / v.min() > 100


def _md_table(header: list[str], rows: list[list]) -> list[str]:
    lines = ["| " + " | ".join(header) + " |", "|" + "---|" * len(header)]
    lines += ["| " + " | ".join(_fmt(x) for x in r) + " |" for r in rows]
    return lines


def _print_table(header: list[str], rows: list[list]) -> None:
    cells = [header] + [[_fmt(x) for x in r] for r in rows]
    widths = [max(len(r[i]) for r in cells) for i in range(len(header))]
    for r in cells:
        print("  " + "  ".join(c.ljust(w) for c, w in zip(r, widths)))


def candidates(rows: list[dict], man: dict) -> list[dict]:
    """Rows grouped by (variant, grid and random values), ranked best first."""
    keys = list(man["grid"]) + list(man["random"])
    obj = man["objective"]
    groups: dict = {}
    for r in rows:
        g = (r["variant"],) + tuple(repr(r[k]) for k in keys)
        groups.setdefault(g, []).append(r)
    out = []
    for rs in groups.values():
        ok = [r for r in rs if not r["diverged"]]
        vals = np.array([_num(r[obj]) for r in ok])
        vals = vals[np.isfinite(vals)]
        out.append(
            {
                "variant": rs[0]["variant"],
                "params": {k: rs[0][k] for k in keys},
                "n": len(rs),
                "success": len(ok) / len(rs),
                "mean": float(vals.mean()) if len(vals) else math.nan,
                "worst": float(vals.max()) if len(vals) else math.nan,
            }
        )
    out.sort(key=lambda c: (-c["success"], c["mean"] if math.isfinite(c["mean"]) else math.inf))
    return out


@contextlib.contextmanager
def _saved(plt, files: list, path: Path, *args, **kw):
    """``plt.subplots(*args, **kw)``; on a clean exit lay it out and save it to ``path``
    (appended to ``files``); always close it."""
    fig, axes = plt.subplots(*args, **kw)
    try:
        yield fig, axes
        fig.tight_layout()
        fig.savefig(path, dpi=110)
        files.append(path)
    finally:
        plt.close(fig)


def summarize(out: str | Path, *, echo: bool = True) -> list[Path]:
    """Write the figures and summary.md of the sweep in ``out``; returns the files written."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    out = Path(out)
    man = read_manifest(out)
    rows = result_rows(out, man)
    if not rows:
        raise ConfigError(f"{out}: no finished rollouts to summarise")
    sdir = out / "summary"
    sdir.mkdir(exist_ok=True)
    files: list[Path] = []
    variants = [v for v in man["variants"] if any(r["variant"] == v for r in rows)]
    by_var = {v: [r for r in rows if r["variant"] == v] for v in variants}
    metrics = [m for m in man["metrics"] if any(math.isfinite(_num(r[m])) for r in rows)]  # skip all-empty metrics

    # success rate
    succ = {v: sum(not r["diverged"] for r in rs) / len(rs) for v, rs in by_var.items()}
    with _saved(plt, files, sdir / "success_rate.png", figsize=(max(4.0, 0.9 * len(variants) + 2), 3.2)) as (fig, ax):
        ax.bar(range(len(variants)), [100 * succ[v] for v in variants], color="tab:green")
        ax.set_xticks(range(len(variants)), variants, rotation=30, ha="right")
        ax.set_ylim(0, 105)
        ax.set_ylabel("did not diverge (%)")
        ax.set_title(f"{man['name']}: success rate")

    # metric distributions
    if metrics:
        nc = min(3, len(metrics))
        nr = math.ceil(len(metrics) / nc)
        with _saved(plt, files, sdir / "metrics_boxplot.png", nr, nc, figsize=(4.2 * nc, 3.0 * nr), squeeze=False) as (
            fig,
            axes,
        ):
            for ax, m in zip(axes.flat, metrics):
                data = []
                for v in variants:
                    x = np.array([_num(r[m]) for r in by_var[v] if not r["diverged"]])
                    data.append(x[np.isfinite(x)])
                ax.boxplot([d if len(d) else [np.nan] for d in data], tick_labels=variants)
                ax.set_title(m)
                if _log_scale(np.concatenate(data) if data else np.zeros(0)):
                    ax.set_yscale("log")
                plt.setp(ax.get_xticklabels(), rotation=30, ha="right")
                ax.grid(alpha=0.3)
            for ax in list(axes.flat)[len(metrics) :]:
                ax.axis("off")
            fig.suptitle(f"{man['name']}: metrics of the rollouts that did not diverge")

    # heat maps over a 2-D grid
    if len(man["grid"]) == 2 and metrics:
        ky, kx = man["grid"]
        for v in variants:
            rs = by_var[v]
            ys = _ordered([r[ky] for r in rs])
            xs = _ordered([r[kx] for r in rs])
            panels = metrics + (["success"] if any(r["diverged"] for r in rows) else [])
            nc = min(3, len(panels))
            nr = math.ceil(len(panels) / nc)
            with _saved(
                plt,
                files,
                sdir / f"heatmap_{_safe(v)}.png",
                nr,
                nc,
                figsize=(1.0 + 0.75 * len(xs) * nc + 1.2 * nc, 0.9 + 0.55 * len(ys) * nr + 0.6 * nr),
                squeeze=False,
            ) as (fig, axes):
                for ax, m in zip(axes.flat, panels):
                    Z = np.full((len(ys), len(xs)), np.nan)
                    bad = np.zeros_like(Z, dtype=bool)
                    for a, yv in enumerate(ys):
                        for b, xv in enumerate(xs):
                            cell = [r for r in rs if r[ky] == yv and r[kx] == xv]
                            if not cell:
                                continue
                            bad[a, b] = any(r["diverged"] for r in cell)
                            if m == "success":
                                Z[a, b] = sum(not r["diverged"] for r in cell) / len(cell)
                                continue
                            vals = np.array([_num(r[m]) for r in cell if not r["diverged"]])
                            vals = vals[np.isfinite(vals)]
                            if len(vals):
                                Z[a, b] = vals.mean()
                    norm = None
                    if m != "success" and _log_scale(Z.ravel()):
                        from matplotlib.colors import LogNorm

                        norm = LogNorm(np.nanmin(Z), np.nanmax(Z))
                    im = ax.imshow(Z, origin="lower", aspect="auto", cmap="viridis", norm=norm)
                    shade = im.norm(Z)
                    for a in range(len(ys)):
                        for b in range(len(xs)):
                            if np.isfinite(Z[a, b]):
                                ax.text(
                                    b,
                                    a,
                                    f"{Z[a, b]:.2g}",
                                    ha="center",
                                    va="center",
                                    fontsize=7,
                                    color="w" if shade[a, b] < 0.6 else "k",
                                )
                            if bad[a, b]:
                                ax.add_patch(
                                    plt.Rectangle((b - 0.5, a - 0.5), 1, 1, fill=False, hatch="xx", edgecolor="r", lw=0)
                                )
                    ax.set_xticks(range(len(xs)), [_fmt(x) for x in xs], rotation=45)
                    ax.set_yticks(range(len(ys)), [_fmt(y) for y in ys])
                    ax.set_xlabel(_label(kx))
                    ax.set_ylabel(_label(ky))
                    ax.set_title(m if m != "success" else "share not diverged")
                    fig.colorbar(im, ax=ax, shrink=0.85)
                for ax in list(axes.flat)[len(panels) :]:
                    ax.axis("off")
                notes = (["mean over the draws in a cell"] if man["random"] or man["monte_carlo"] else []) + (
                    ["hatched: a rollout diverged"] if bad.any() else []
                )
                fig.suptitle(f"{man['name']} / {v}" + (f" ({'; '.join(notes)})" if notes else ""))

    # tables
    n_total = len(man["jobs"])
    n_div = sum(bool(r["diverged"]) for r in rows)
    lines = [
        f"# Sweep {man['name']} ({man['plant']})",
        "",
        f"{len(rows)} of {n_total} rollouts finished, {n_div} diverged. "
        f"Objective: `{man['objective']}` (lowest first).",
        "",
        "## Success rate",
        "",
    ]
    srows = [[v, len(by_var[v]), sum(not r["diverged"] for r in by_var[v]), f"{100 * succ[v]:.0f} %"] for v in variants]
    lines += _md_table(["variant", "rollouts", "did not diverge", "success rate"], srows)
    lines += ["", "## Metrics per variant", "", "Median [min, max] over the rollouts that did not diverge.", ""]
    mrows = []
    for v in variants:
        cells = [v]
        for m in metrics:
            x = np.array([_num(r[m]) for r in by_var[v] if not r["diverged"]])
            x = x[np.isfinite(x)]
            cells.append(f"{np.median(x):.3g} [{x.min():.3g}, {x.max():.3g}]" if len(x) else "n/a")
        mrows.append(cells)
    lines += _md_table(["variant", *metrics], mrows)
    cands = candidates(rows, man)
    pkeys = list(man["grid"]) + list(man["random"])
    mc = bool(man["monte_carlo"])
    header = ["rank", "variant", *[_label(k) for k in pkeys], "rollouts", "success", f"mean {man['objective']}"] + (
        [f"worst {man['objective']}"] if mc else []
    )
    crows = [
        [i + 1, c["variant"], *[c["params"][k] for k in pkeys], c["n"], f"{100 * c['success']:.0f} %", c["mean"]]
        + ([c["worst"]] if mc else [])
        for i, c in enumerate(cands[:TOP])
    ]
    ranked = any(math.isfinite(c["mean"]) for c in cands)
    if ranked:
        lines += ["", f"## Best candidates (top {min(TOP, len(cands))} of {len(cands)})", ""]
        lines += _md_table(header, crows)
    else:
        unranked = (
            f"no candidate ranked: the objective `{man['objective']}` is n/a in every "
            "rollout that did not diverge (choose an objective the runs reach, e.g. one "
            "of the metrics above)"
        )
        lines += ["", "## Best candidates", "", unranked[0].upper() + unranked[1:] + "."]
    lines += ["", "## Figures", ""] + [f"![{p.stem}]({p.name})" for p in files]
    files.append(sdir / "summary.md")
    files[-1].write_text("\n".join(lines) + "\n")
    if echo:
        print(f"sweep {man['name']}: {len(rows)} of {n_total} rollouts, {n_div} diverged")
        _print_table(["variant", "rollouts", "did not diverge", "success rate"], srows)
        if ranked:
            print(f"best candidates by {man['objective']}:")
            _print_table(header, crows)
        else:
            print(unranked)
    return files


def _ordered(vals: list) -> list:
    out = []
    for v in vals:
        if v not in out:
            out.append(v)
    try:
        return sorted(out)
    except TypeError:
        return out


def _safe(name: str) -> str:
    return "".join(c if c.isalnum() or c in "-_" else "_" for c in name)
