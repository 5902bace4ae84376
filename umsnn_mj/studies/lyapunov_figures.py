"""Figures of :mod:`umsnn_mj.studies.lyapunov`, drawn from the files it wrote (nothing is rerun).

make_figures(out) draws whichever of these the folder has data for:
  departure.png   |q2 - q2d| (max per second, log) against t, per perturbation, two time steps,
                  with eq 51's own separation |q2d(eps) - q2d(0)| and the closed-loop separation
                  |q2(eps) - q2(0)| (plant-side perturbations)
  lyapunov.png    Benettin's local exponent per 100 s along the reference, and its running mean
  torque.png      first t with |tau| > 60 N m per preset and perturbation
  candidates.png  max |tau| per second over the hour, per candidate and perturbation
  q2_hour.png     q2 and q2d over the hour for a chosen candidate, and their difference
  cart.png        |x - x_d| against t (linear and log axes) for the cart
"""

from __future__ import annotations

import glob
import json
from contextlib import contextmanager
from pathlib import Path

import numpy as np

from umsnn_mj.studies.lyapunov import load_case


@contextmanager
def _figure(path: Path, *args, **kw):
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(*args, **kw)
    try:
        yield fig, ax
        fig.tight_layout()
        fig.savefig(path, dpi=120)
    finally:
        plt.close(fig)


def _cases(out: Path, pattern: str) -> list[dict]:
    return sorted((load_case(f) for f in glob.glob(str(out / pattern))), key=lambda d: d["case"]["eps"])


def _departure(out: Path, files: list) -> None:
    dts = ("0.001", "0.0005")
    if not any(_cases(out, f"departure_dt{dt}_eps*.json") for dt in dts):
        return
    import matplotlib.cm as cm

    path = out / "departure.png"
    with _figure(path, 2, 2, figsize=(13, 9), sharey=True) as (fig, axes):
        for col, dt in enumerate(dts):
            ref = _cases(out, f"departure_dt{dt}_eps*.json")
            plant = _cases(out, f"departure_plant_dt{dt}_eps*.json")
            eps_all = sorted({d["case"]["eps"] for d in ref + plant if d["case"]["eps"] > 0})
            colour = {e: cm.viridis(i / max(1, len(eps_all) - 1)) for i, e in enumerate(eps_all)}
            ax = axes[0, col]
            zf = out / f"zero_sep_dt{float(dt):g}.npz"
            if zf.exists():
                z = np.load(zf)
                for j, e in enumerate(z["eps"]):
                    ax.semilogy(z["t"][1:], z["sep"][1:, j], ":", color=colour.get(float(e), "grey"), lw=1)
            for d in ref:
                s, e = d["series"], d["case"]["eps"]
                c = "k" if e == 0 else colour[e]
                ax.semilogy(
                    s["t"],
                    s["q2err"],
                    color=c,
                    lw=1.6 if e == 0 else 0.8,
                    zorder=3 if e else 4,
                    label=f"eps = {e:.0e}" if e else "eps = 0",
                )
                if d["summary"]["diverged"]:
                    ax.plot(s["t"][-1], s["q2err"][-1], "x", color=c, ms=8)
            ax.set_title(
                f"dt = {dt} s. solid: closed loop, |q2 - q2d| max per s (x: diverged)\n"
                "dotted: eq 51 alone, |q2d(eps) - q2d(0)|",
                fontsize=10,
            )
            ax.set_xlim(0, 620)
            ax.set_ylabel("rad")
            ax.legend(fontsize=7, ncol=2)
            ax = axes[1, col]
            base = next((d for d in ref if d["case"]["eps"] == 0), None)
            if base is not None:
                for d in plant:
                    e = d["case"]["eps"]
                    n = min(len(base["series"]["q2"]), len(d["series"]["q2"]))
                    sep = np.abs(d["series"]["q2"][:n] - base["series"]["q2"][:n])
                    ax.semilogy(
                        d["series"]["t"][:n], np.maximum(sep, 1e-16), color=colour[e], lw=0.8, label=f"eps = {e:.0e}"
                    )
            lf = out / "benettin.json"
            if lf.exists():
                lam = json.loads(lf.read_text())[f"{float(dt):g}"]["lambda"]
                tt = np.array([20.0, 300.0])
                ax.semilogy(
                    tt, 1e-8 * np.exp(lam * (tt - 20)), "r--", lw=1.5, label=f"slope {lam:.3f}/s (Benettin, 1 h)"
                )
            ax.set_title("closed loop, plant started eps off: |q2(eps) - q2(0)| (sampled each s)")
            ax.set_xlim(0, 620)
            ax.set_xlabel("t (s)")
            ax.set_ylabel("rad")
            ax.legend(fontsize=7, ncol=2)
    files.append(path)


def _lyapunov(out: Path, files: list) -> None:
    fs = sorted(glob.glob(str(out / "benettin_dt*.npz")))
    if not fs:
        return
    path = out / "lyapunov.png"
    with _figure(path, figsize=(10, 4.5)) as (fig, ax):
        for f in fs:
            z = np.load(f)
            t, g = z["t"], z["g"]
            nb = len(g) // 100
            blocks = g[: nb * 100].reshape(nb, 100).mean(axis=1)
            lab = Path(f).stem.replace("benettin_", "")
            ax.step(t[: nb * 100 : 100] + 100, blocks, where="pre", label=f"{lab}: per 100 s")
            ax.plot(t, np.cumsum(g) / np.arange(1, len(g) + 1), lw=2, label=f"{lab}: running mean")
        ax.axhline(0, color="k", lw=0.5)
        ax.set_xlabel("t (s)")
        ax.set_ylabel("log growth per s (1/s)")
        ax.set_title("Largest Lyapunov exponent of eq 51 along the default reference (Benettin, d0 = 1e-8, 1 s)")
        ax.legend(fontsize=8)
    files.append(path)


def _torque(out: Path, files: list) -> None:
    cs = _cases(out, "torque_*.json")
    if not cs:
        return
    path = out / "torque.png"
    with _figure(path, figsize=(9, 4.5)) as (fig, ax):
        presets = sorted({d["case"]["preset"] for d in cs})
        for k, pre in enumerate(presets):
            rows = [d for d in cs if d["case"]["preset"] == pre]
            x = np.arange(len(rows)) + 0.15 * (k - 0.5)
            y = [d["summary"]["t_tau_over"] or np.nan for d in rows]
            ax.plot(x, y, "o", label=pre)
            ax.set_xticks(np.arange(len(rows)), [f"{d['case']['eps']:.0e}" for d in rows], rotation=45)
        ax.set_xlabel("eps = q2(0) - q2d(0) (rad)")
        ax.set_ylabel("first t with |tau| > 60 N m (s)")
        ax.set_title("Printed law (Theorem 2 default, Theorem 1): when the torque leaves 60 N m")
        ax.legend()
    files.append(path)


def _cand_name(d: dict) -> str:
    """Candidate of a case: cand_<name>_eps..., and the printed law's default-preset runs."""
    n = d["case"]["name"]
    return "printed" if n.startswith("torque_default") else n[len("cand_") :].split("_eps")[0]


def _candidate_cases(out: Path) -> tuple[list[dict], list[str]]:
    from umsnn_mj.studies.lyapunov import CANDIDATES

    cs = _cases(out, "torque_default_*.json") + _cases(out, "cand_*.json")
    have = {_cand_name(d) for d in cs}
    return cs, [n for n in ("printed", *CANDIDATES) if n in have]


def _candidates(out: Path, files: list) -> None:
    cs, names = _candidate_cases(out)
    if not cs:
        return
    path = out / "candidates.png"
    ncol = 3
    nrow = (len(names) + ncol - 1) // ncol
    with _figure(path, nrow, ncol, figsize=(5 * ncol, 3.4 * nrow), sharex=True, sharey=True, squeeze=False) as (
        fig,
        axes,
    ):
        for i, nm in enumerate(names):
            ax = axes[i // ncol, i % ncol]
            for d in cs:
                if _cand_name(d) != nm:
                    continue
                s = d["series"]
                ax.semilogy(s["t"], s["tau"], lw=0.6)
                if d["summary"]["diverged"]:
                    ax.plot(s["t"][-1], s["tau"][-1], "kx")
            ax.axhline(60, color="r", lw=0.8, ls="--")
            ax.set_title(nm, fontsize=9)
        for ax in axes[-1]:
            ax.set_xlabel("t (s)")
        for ax in axes[:, 0]:
            ax.set_ylabel("max |tau| per s (N m)")
        for j in range(len(names), nrow * ncol):
            axes[j // ncol, j % ncol].axis("off")
    files.append(path)


def _q2_hour(out: Path, files: list, name: str = "tau_n_max40+wrap") -> None:
    cs = _cases(out, f"cand_{name}_eps*.json")
    if not cs:
        return
    path = out / "q2_hour.png"
    with _figure(path, 2, 1, figsize=(11, 7), sharex=True) as (fig, (a1, a2)):
        d = next((d for d in cs if d["case"]["eps"] == 0), cs[0])
        s = d["series"]
        a1.plot(s["t"], s["q2"], label="q2 (MuJoCo)")
        a1.plot(s["t"], s["q2d"], label="q2d (eq 51)")
        a1.set_ylabel("rad (unwrapped)")
        a1.set_title(f"candidate {name}, eps = {d['case']['eps']:g}: the passive link over the hour")
        a1.legend()
        for d in cs:
            s = d["series"]
            wrapped = np.abs(np.angle(np.exp(1j * (s["q2"] - s["q2d"]))))
            a2.semilogy(s["t"], np.maximum(wrapped, 1e-12), lw=0.6, label=f"{d['case']['eps']:.0e}")
        a2.set_ylabel("|q2 - q2d| wrapped to [0, pi] (rad)")
        a2.set_xlabel("t (s)")
        a2.legend(fontsize=7, ncol=3)
    files.append(path)


def _cart(out: Path, files: list) -> None:
    cs = _cases(out, "cart_*.json")
    if not cs:
        return
    path = out / "cart.png"
    with _figure(path, 1, 2, figsize=(12, 4.5)) as (fig, (a1, a2)):
        for d in cs:
            s = d["series"]
            lab = f"eps = {d['case']['eps']:g} m"
            a1.plot(s["t"], s["q2err"] * 1e3, lw=0.8, label=lab)
            a2.loglog(s["t"], s["q2err"], lw=0.8, label=lab)
        tt = np.array([1.0, 30.0])
        a2.loglog(tt, 1e-4 * tt, "k--", lw=0.8, label="slope 1 (linear growth)")
        a1.set_xlabel("t (s)")
        a1.set_ylabel("max |x - x_d| per 0.1 s (mm)")
        a2.set_xlabel("t (s)")
        a2.set_ylabel("m")
        a1.legend(fontsize=8)
        a2.legend(fontsize=8)
        a1.set_title("vibro-cart default: the passive coordinate against x_d")
    files.append(path)


def _matched(out: Path, files: list) -> None:
    """The hour with q2d's friction sgn and tanh (matched_* runs): |q2 - q2d| raw and wrapped,
    sampled each second, and q2, q2d themselves."""
    cs = sorted((load_case(f) for f in glob.glob(str(out / "matched_*.json"))), key=lambda d: d["case"]["name"])
    if not cs:
        return
    path = out / "matched.png"
    with _figure(path, 2, 1, figsize=(9, 6), sharex=True) as (_, axes):
        for d in cs:
            s = d["series"]
            name = d["case"]["name"].removeprefix("matched_")
            ls = "-" if name.startswith("sgn") else "--"
            w = np.abs(np.angle(np.exp(1j * (s["q2"] - s["q2d"]))))
            axes[0].semilogy(s["t"], np.maximum(w, 1e-6), ls, lw=0.7, label=name)
            if name.endswith("eps0"):
                axes[1].plot(s["t"], s["q2d"], ls, lw=1.0, label=f"q2d, {name}")
                axes[1].plot(s["t"], s["q2"], ls, lw=0.6, alpha=0.6, label=f"q2, {name}")
        axes[0].set_ylabel("wrapped abs(q2 - q2d) (rad)")
        axes[0].set_title(
            "default arm, 1 h: q2d's friction sgn (solid) and tanh of the fitted width (dashed)", fontsize=9
        )
        axes[0].legend(fontsize=7, ncol=2)
        axes[1].set_ylabel("rad")
        axes[1].set_xlabel("t (s)")
        axes[1].legend(fontsize=7, ncol=2)
    files.append(path)


def make_figures(out: Path, *, q2_candidate: str = "tau_n_max40+wrap") -> list[Path]:
    out = Path(out)
    files: list[Path] = []
    for f in (_departure, _lyapunov, _torque, _candidates, _cart, _matched):
        f(out, files)
    _q2_hour(out, files, q2_candidate)
    for p in files:
        print(p)
    return files


# --- tables (markdown) ---------------------------------------------------------------------------

DEPARTURE_TIMES = (1, 3, 10, 20, 60, 100, 150, 200, 300, 400, 600)
FIT_START, FIT_END = 20.0, 300.0  # s: after the 3 s ramp's transient; before the first divergence


def _fmt(x, spec=".2g"):
    return "-" if x is None or (isinstance(x, float) and not np.isfinite(x)) else f"{x:{spec}}"


def departure_tables(out: Path) -> str:
    """|q2 - q2d| (max over the second ending at t) per perturbation and time step; the closed
    loop's separation |q2(eps) - q2(0)|; growth-rate fits."""
    from umsnn_mj.studies.lyapunov import fit_growth

    lines = []
    head = "| eps (rad) | " + " | ".join(f"{t} s" for t in DEPARTURE_TIMES) + " | end |"
    sep = "|" + "---|" * (len(DEPARTURE_TIMES) + 2)
    fits = {}  # (series, dt) -> {eps: (slope, se, t0, t1)}

    def fit(t, d, d_hi):
        keep = t <= FIT_END
        return fit_growth(t[keep], d[keep], t_lo=FIT_START, d_hi=d_hi)

    for dt in ("0.001", "0.0005"):
        for kind, pat in (
            ("|q2 - q2d|, reference started eps below the plant", f"departure_dt{dt}_eps*.json"),
            ("|q2 - q2d|, plant started eps above q2d(0)", f"departure_plant_dt{dt}_eps*.json"),
        ):
            cs = _cases(out, pat)
            if not cs:
                continue
            lines += [
                f"\n**dt = {dt} s: {kind}** (max over the second ending at t; end = how the run ended)\n",
                head,
                sep,
            ]
            for d in cs:
                q = d["series"]["q2err"]
                cells = [_fmt(q[t - 1]) if t <= len(q) else "-" for t in DEPARTURE_TIMES]
                s = d["summary"]
                end = f"diverged {s['t_end']:.1f} s" if s["diverged"] else f"ran {s['t_end']:.0f} s"
                lines.append(f"| {d['case']['eps']:.0e} | " + " | ".join(cells) + f" | {end} |")
        for d in _cases(out, f"departure_dt{dt}_eps*.json"):
            fits.setdefault(("closed loop max abs(q2 - q2d) per s (d_hi 1 rad)", dt), {})[d["case"]["eps"]] = fit(
                d["series"]["t"], d["series"]["q2err"], 1.0
            )
        base = next((d for d in _cases(out, f"departure_dt{dt}_eps*.json") if d["case"]["eps"] == 0), None)
        cs = _cases(out, f"departure_plant_dt{dt}_eps*.json")
        if base is not None and cs:
            lines += [f"\n**dt = {dt} s: closed-loop separation |q2(eps) - q2(0)|** (q2 sampled at t)\n", head, sep]
            for d in cs:
                n = min(len(base["series"]["q2"]), len(d["series"]["q2"]))
                sp = np.abs(d["series"]["q2"][:n] - base["series"]["q2"][:n])
                tt = d["series"]["t"][:n]
                cells = [_fmt(sp[t - 1]) if t <= n else "-" for t in DEPARTURE_TIMES]
                lines.append(f"| {d['case']['eps']:.0e} | " + " | ".join(cells) + f" | {tt[-1]:.0f} s |")
                fits.setdefault(("closed-loop separation abs(q2(eps) - q2(0))", dt), {})[d["case"]["eps"]] = fit(
                    tt, sp, 1e-2
                )
        z = out / f"zero_sep_dt{float(dt):g}.npz"
        if z.exists():
            zz = np.load(z)
            lines += [
                f"\n**dt = {dt} s: eq 51 alone, |q2d(eps) - q2d(0)|** (at t)\n",
                head.replace(" end |", " 3600 s |"),
                sep,
            ]
            for j, e in enumerate(zz["eps"]):
                tt, sp = zz["t"], zz["sep"][:, j]
                cells = [_fmt(sp[int(t)]) for t in DEPARTURE_TIMES]
                lines.append(f"| {e:.0e} | " + " | ".join(cells) + f" | {_fmt(sp[-1])} |")
                fits.setdefault(("eq 51 alone abs(q2d(eps) - q2d(0))", dt), {})[float(e)] = fit(tt, sp, 1e-2)
    if fits:
        eps_cols = sorted({e for v in fits.values() for e in v})
        lines += [
            f"\n**Growth-rate fits**: least-squares slope of log d against t (1/s) +- its standard error, "
            f"over t in [{FIT_START:g}, {FIT_END:g}] s, stopped at the first d >= d_hi "
            "(1e-2 rad for separations, 1 rad for abs(q2 - q2d)); '-' = fewer than 10 samples\n",
            "| series | dt (s) | " + " | ".join(f"{e:.0e}" for e in eps_cols) + " |",
            "|---|---|" + "---|" * len(eps_cols),
        ]
        for (kind, dt), v in fits.items():
            cells = [(f"{v[e][0]:.4f} +- {v[e][1]:.4f}" if v.get(e) else "-") for e in eps_cols]
            lines.append(f"| {kind} | {dt} | " + " | ".join(cells) + " |")
        for kind in ("eq 51 alone abs(q2d(eps) - q2d(0))", "closed-loop separation abs(q2(eps) - q2(0))"):
            sl = [f[0] for (k, dt), v in fits.items() if k == kind for e, f in v.items() if f and 0 < e <= 1e-5]
            if len(sl) > 1:
                lines.append(
                    f"\n{kind}, eps <= 1e-5, both dt ({len(sl)} fits): mean {np.mean(sl):.4f}, "
                    f"sd {np.std(sl, ddof=1):.4f}, range {min(sl):.4f}-{max(sl):.4f} 1/s"
                )
    lf = out / "benettin.json"
    if lf.exists():
        b = json.loads(lf.read_text())
        lines += [
            "\n**Benettin (eq 51 alone, d0 = 1e-8, renormalised each second, 8 directions, 3600 s)**\n",
            "| dt (s) | lambda (1/s) | s.e. over 100-s blocks | per-direction range |",
            "|---|---|---|---|",
        ]
        for k, v in b.items():
            lines.append(
                f"| {k} | {v['lambda']:.4f} | {v['stderr_blocks']:.4f} | "
                f"{min(v['lambda_per_direction']):.4f}-{max(v['lambda_per_direction']):.4f} |"
            )
    return "\n".join(lines)


def torque_table(out: Path) -> str:
    cs = _cases(out, "torque_*.json")
    if not cs:
        return ""
    lines = [
        "| preset | eps (rad) | first t with abs(tau) > 60 N m (s) | diverged at (s) | max abs(tau) (N m) |",
        "|---|---|---|---|---|",
    ]
    for pre in sorted({d["case"]["preset"] for d in cs}):
        rows = [d for d in cs if d["case"]["preset"] == pre]
        for d in rows:
            s = d["summary"]
            lines.append(
                f"| {pre} | {d['case']['eps']:.0e} | {_fmt(s['t_tau_over'], '.2f')} | "
                f"{_fmt(s['t_end'], '.2f') if s['diverged'] else 'no (3600 s)'} | {s['max_tau']:.3g} |"
            )
        ts = [d["summary"]["t_tau_over"] for d in rows if d["summary"]["t_tau_over"] is not None]
        if ts:
            lines.append(
                f"| {pre} | all {len(rows)} | min {min(ts):.1f}, median {np.median(ts):.1f}, "
                f"max {max(ts):.1f} ({len(ts)} of {len(rows)} exceed) | | |"
            )
    return "\n".join(lines)


def candidate_table(out: Path) -> str:
    cs, names = _candidate_cases(out)
    if not cs:
        return ""
    lines = [
        "| candidate | eps (rad) | diverged (t) | max abs(tau) | t first abs(tau) > 60 | RMS q1 err t > 10 s | "
        "max abs(q2 - q2d) (unwrapped) | wrapped, RMS t > 10 s | eta range | saturated steps |",
        "|---|---|---|---|---|---|---|---|---|---|",
    ]
    summary = []
    for nm in names:
        rows = sorted((d for d in cs if _cand_name(d) == nm), key=lambda d: d["case"]["eps"])
        ok = 0
        for d in rows:
            s = d["summary"]
            passed = (
                not s["diverged"]
                and s["t_end"] >= 3599.0
                and s["max_tau"] <= 60.0
                and s["rms_q1"] is not None
                and s["rms_q1"] <= 1e-3
            )
            ok += passed
            lines.append(
                f"| {nm} | {d['case']['eps']:.0e} | {_fmt(s['t_end'], '.1f') + ' s' if s['diverged'] else 'no'} | "
                f"{s['max_tau']:.3g} | {_fmt(s['t_tau_over'], '.1f')} | {_fmt(s['rms_q1'], '.2e')} | "
                f"{s['max_q2']:.3g} | {_fmt(s.get('q2wrap_rms_late'), '.3g')} | "
                f"[{s['eta_min']:.3g}, {s['eta_max']:.3g}] | {_fmt(s.get('sat_frac'), '.2e')} |"
            )
        summary.append(f"| {nm} | {ok} of {len(rows)} |")
    lines += ["", "| candidate | meets all targets (3600 s, abs(tau) <= 60, RMS q1 <= 1e-3) |", "|---|---|", *summary]
    return "\n".join(lines)


def write_tables(out: Path) -> Path:
    out = Path(out)
    parts = [
        "## Departure and growth rate\n",
        departure_tables(out),
        "\n## First |tau| > 60 N m\n",
        torque_table(out),
        "\n## Candidates\n",
        candidate_table(out),
        "\n## Robustness of chosen candidates\n",
        robust_table(out),
        "\n## q2 over the hour\n",
        hour_q2_table(out),
        "\n",
        plant_separation_table(out),
        "\n## The exponent of eq 51 over variants and starts\n",
        ablation_table(out),
        "\n## The passive joint's friction in MuJoCo\n",
        friction_tables(out),
        "\n## The hour with q2d's friction sgn and tanh of the fitted width\n",
        matched_table(out),
        "\n## Cart\n",
        cart_table(out),
    ]
    path = out / "TABLES.md"
    path.write_text("\n".join(parts) + "\n")
    return path


def cart_table(out: Path) -> str:
    """|x - x_d| at a few times; power-law and exponential fits of its growth over t >= 3 s
    (after the first stroke): a neutral passive coordinate drifts linearly (log-log slope ~ 1)."""
    cs = _cases(out, "cart_*.json")
    if not cs:
        return ""
    times = (1.0, 2.2, 4.9, 7.6, 10.3, 15.7, 21.1, 26.5, 29.2)
    lines = [
        "| run | "
        + " | ".join(f"{t:g} s" for t in times)
        + " | log-log slope (R^2) | exp rate 1/s (R^2) | travel x(end) - x(0) | x_d travel |",
        "|---|" + "---|" * (len(times) + 4),
    ]
    base = next((d for d in cs if d["case"]["eps"] == 0), None)
    for d in cs:
        s = d["series"]
        t, e = s["t"], s["q2err"]
        cells = [_fmt(e[min(len(e) - 1, int(round(tt / 0.1)) - 1)], ".3g") for tt in times]
        m = (t >= 3.0) & (e > 0)
        lt, le = np.log(t[m]), np.log(e[m])
        p1 = np.polyfit(lt, le, 1)
        r1 = 1 - np.var(le - np.polyval(p1, lt)) / np.var(le)
        p2 = np.polyfit(t[m], le, 1)
        r2 = 1 - np.var(le - np.polyval(p2, t[m])) / np.var(le)
        travel = float(s["q2"][-1] - s["q2"][0])
        travel_d = float(s["q2d"][-1] - s["q2d"][0])
        name = f"{d['case'].get('where', 'reference')} eps = {d['case']['eps']:g} m"
        lines.append(
            f"| {name} | " + " | ".join(cells) + f" | {p1[0]:.2f} ({r1:.2f}) | {p2[0]:.3f} ({r2:.2f}) | "
            f"{100 * travel:.2f} cm | {100 * travel_d:.2f} cm |"
        )
    if base is not None:
        for d in cs:
            if d is base:
                continue
            n = min(len(d["series"]["q2"]), len(base["series"]["q2"]))
            sep = d["series"]["q2"][:n] - base["series"]["q2"][:n]
            idx = [min(n - 1, int(round(tt / 0.1)) - 1) for tt in times]
            lines.append(
                f"\nSeparation x(eps) - x(0) of the plant (eps = {d['case']['eps']:g} m at t = 0): "
                + ", ".join(f"{times[i]:g} s: {sep[j]:.3g}" for i, j in enumerate(idx))
                + " m"
            )
    return "\n".join(lines)


def robust_table(out: Path) -> str:
    cs = sorted((load_case(f) for f in glob.glob(str(out / "robust_*.json"))), key=lambda d: d["case"]["name"])
    if not cs:
        return ""
    lines = [
        "| run | diverged (t) | max abs(tau) | t first abs(tau) > 60 | RMS q1 err t > 10 s | "
        "max abs(q2 - q2d) unwrapped | wrapped, RMS t > 10 s | eta range | saturated steps | meets targets |",
        "|---|---|---|---|---|---|---|---|---|---|",
    ]
    for d in cs:
        s = d["summary"]
        ok = not s["diverged"] and s["t_end"] >= 3599.0 and s["max_tau"] <= 60.0 and s["rms_q1"] <= 1e-3
        lines.append(
            f"| {d['case']['name'][len('robust_') :]} | {_fmt(s['t_end'], '.1f') + ' s' if s['diverged'] else 'no'} | "
            f"{s['max_tau']:.3g} | {_fmt(s['t_tau_over'], '.1f')} | {_fmt(s['rms_q1'], '.2e')} | "
            f"{s['max_q2']:.3g} | {_fmt(s.get('q2wrap_rms_late'), '.3g')} | [{s['eta_min']:.3g}, {s['eta_max']:.3g}] | "
            f"{_fmt(s.get('sat_frac'), '.2f')} | {'yes' if ok else 'no'} |"
        )
    return "\n".join(lines)


HOUR_TIMES = (10, 100, 300, 600, 1000, 1500, 2000, 3000, 3600)


def plant_separation_table(out: Path, cand: str = "tau_n_max40+wrap") -> str:
    """Over the hour, with a law that holds: the plant started eps off (robust plant_* runs)
    against the unperturbed run (cand_<cand>_eps0): |q2(eps) - q2(0)|, whole turns between them
    at 3600 s, the wrapped separation then, and the log slope of the separation over t > 1000 s."""
    base_f = out / f"cand_{cand}_eps0.json"
    rows = sorted(glob.glob(str(out / f"robust_{cand}_plant_*.json")))
    if not base_f.exists() or not rows:
        return ""
    b = load_case(base_f)["series"]
    lines = [
        f"candidate {cand}; |q2(eps) - q2(0)| (rad) at t, plant started eps off (same q2d(t))\n",
        "| eps | " + " | ".join(f"{t} s" for t in HOUR_TIMES) + " | turns apart at 3600 s | wrapped at 3600 s | "
        "slope of log sep, t > 1000 s (1/s) |",
        "|---|" + "---|" * (len(HOUR_TIMES) + 3),
    ]
    for f in rows:
        d = load_case(f)
        s = d["series"]
        sep = np.abs(s["q2"] - b["q2"])
        t = s["t"]
        m = (t > 1000) & (sep > 0)
        slope = np.polyfit(t[m], np.log(sep[m]), 1)[0] if m.sum() > 10 else float("nan")
        turns = (s["q2"][-1] - b["q2"][-1]) / (2 * np.pi)
        wrapped = abs(np.angle(np.exp(1j * (s["q2"][-1] - b["q2"][-1]))))
        lines.append(
            f"| {d['case']['eps']:.0e} | "
            + " | ".join(_fmt(sep[t_ - 1]) for t_ in HOUR_TIMES)
            + f" | {turns:.2f} | {wrapped:.2g} | {slope:.4f} |"
        )
    return "\n".join(lines)


def hour_q2_table(out: Path, cand: str = "tau_n_max40+wrap") -> str:
    """What q2 does over the hour under a law that holds, per perturbation of the reference:
    the plant's q2 against the unperturbed run, the reference's spread, the wrapped error late."""
    cs = _cases(out, f"cand_{cand}_eps*.json")
    b = next((d for d in cs if d["case"]["eps"] == 0), None)
    if b is None:
        return ""
    b = b["series"]
    lines = [
        f"candidate {cand}; the reference started eps below the plant\n",
        "| eps | max_t abs(q2(eps) - q2(0)) plant | max_t abs(q2d(eps) - q2d(0)) reference | q2(3600) | q2d(3600) | "
        "wrapped abs(q2 - q2d), t > 2600 s: median | max | fraction < 0.01 rad |",
        "|---|---|---|---|---|---|---|---|",
    ]
    for d in cs:
        s = d["series"]
        w = np.abs(np.angle(np.exp(1j * (s["q2"] - s["q2d"]))))
        # the hour's last 1000 s; a run shorter than that, its last 28 %
        late = s["t"] > (2600.0 if s["t"][-1] > 2600.0 else 0.72 * s["t"][-1])
        lines.append(
            f"| {d['case']['eps']:.0e} | {np.abs(s['q2'] - b['q2']).max():.3g} | "
            f"{np.abs(s['q2d'] - b['q2d']).max():.3g} | {s['q2'][-1]:.1f} | {s['q2d'][-1]:.1f} | "
            f"{np.median(w[late]):.2g} | {w[late].max():.2g} | {np.mean(w[late] < 0.01):.2f} |"
        )
    return "\n".join(lines)


def matched_table(out: Path) -> str:
    """The hour of the default arm with q2d's friction as printed (sgn) and as tanh of the width
    fitted to the force reading of MuJoCo's elbow: per law and start, the first t at which |q2 - q2d|
    (max per second, raw) exceeds 0.05 and 1 rad, its value at a few times, and the wrapped
    error over the last 1000 s; then how far the two q2d(t) (and the two plants' q2) are apart."""
    cs = sorted((load_case(f) for f in glob.glob(str(out / "matched_*.json"))), key=lambda d: d["case"]["name"])
    if not cs:
        return ""
    lines = [
        "default preset, 1 h; q2d's Coulomb term per reference.q2d_friction (tanh: the width fitted "
        "to the force reading of MuJoCo's elbow along the reference, `friction` command)\n",
        "| run | first t, abs(q2 - q2d) > 0.05 rad | > 1 rad | "
        + " | ".join(f"{t} s" for t in HOUR_TIMES)
        + " | wrapped, t > 2600 s: median | fraction < 0.01 rad | wrapped < 0.01 rad from |",
        "|---|---|---|" + "---|" * (len(HOUR_TIMES) + 3),
    ]

    def first(t, x, lim):
        i = np.nonzero(x > lim)[0]
        return f"{t[i[0]]:.0f} s" if len(i) else "never"

    for d in cs:
        s = d["series"]
        t, e = s["t"], s["q2err"]
        w = np.abs(np.angle(np.exp(1j * (s["q2"] - s["q2d"]))))
        late = t > (2600.0 if t[-1] > 2600.0 else 0.72 * t[-1])
        cells = [_fmt(e[np.searchsorted(t, t_)]) if t_ <= t[-1] else "-" for t_ in HOUR_TIMES]
        over = np.nonzero(w >= 0.01)[0]
        settled = (
            "never" if len(over) and over[-1] == len(w) - 1 else (f"{t[over[-1] + 1]:.0f} s" if len(over) else "start")
        )
        lines.append(
            f"| {d['case']['name'].removeprefix('matched_')} | {first(t, e, 0.05)} | {first(t, e, 1.0)} | "
            + " | ".join(cells)
            + f" | {np.median(w[late]):.2g} | {np.mean(w[late] < 0.01):.2f} | {settled} |"
        )
    by = {d["case"]["name"]: d["series"] for d in cs}
    pairs = [(n, n.replace("matched_sgn_", "matched_tanh", 1)) for n in by if n.startswith("matched_sgn_")]
    for a, _ in pairs:
        b = next((m for m in by if m.startswith("matched_tanh") and m.endswith(a.removeprefix("matched_sgn"))), None)
        if b is None:
            continue
        n = min(len(by[a]["t"]), len(by[b]["t"]))
        dq2d = np.abs(by[a]["q2d"][:n] - by[b]["q2d"][:n])
        dq2 = np.abs(by[a]["q2"][:n] - by[b]["q2"][:n])
        t = by[a]["t"][:n]
        lines.append(
            f"\n{a.removeprefix('matched_sgn_')}: sgn against tanh, max abs(q2d_sgn - q2d_tanh) "
            f"{dq2d[t <= 100].max():.2g} rad up to 100 s, {dq2d.max():.3g} over the hour; "
            f"the plants' q2: {dq2[t <= 100].max():.2g} / {dq2.max():.3g} rad"
        )
    return "\n".join(lines)


def friction_tables(out: Path) -> str:
    """The elbow's friction in MuJoCo (``friction`` command) against sgn and tanh, and eq 51 per
    friction law against MuJoCo's passive joint along q1d (``lawfit`` command)."""
    lines = []
    f = out / "passive_friction.json"
    if f.exists():
        r = json.loads(f.read_text())
        grid = np.array([float(e) for e in r["reference"]["rms_tanh"]])
        show = [grid[np.argmin(np.abs(np.log(grid / e)))] for e in (1e-3, 1e-4, 2e-5, 1e-5, 1e-6)]
        lines += [
            f"MuJoCo's elbow friction (frictionloss c2 = {r['c2']:g} N m, timestep {r['timestep']:g} s, "
            f"{r['duration']:g} s per motion): RMS of f - (-c2 law(v)) in N m over every step\n",
            "| motion | sgn | none | "
            + " | ".join(f"tanh {e:.2g}" for e in show)
            + " | best tanh eps (rad/s) | max abs(v) with abs(f) < c2/2 (rad/s) | c2 abs(v)/abs(f) there, median |",
            "|---|---|---|" + "---|" * (len(show) + 3),
        ]
        for k in ("reversal", "sticking", "reference"):
            d = r[k]
            rt = {float(e): v for e, v in d["rms_tanh"].items()}
            lines.append(
                f"| {k}: {r.get('motions', {}).get(k, '')} | {d['rms_sgn']:.2e} | {d['rms_none']:.2e} | "
                + " | ".join(f"{rt[e]:.2e}" for e in show)
                + f" | {d['eps_best']:.2g} | {_fmt(d['band_max_abs_v'])} | {_fmt(d['eps_slope_median'])} |"
            )
    f = out / "friction_law_vs_plant.json"
    if f.exists():
        res = json.loads(f.read_text())
        for dt, r in res.items():
            lines += [
                f"\neq 51 driven by MuJoCo's measured q1 against MuJoCo's q2 (shoulder on q1d, tau_d2, "
                f"no law), timestep {dt} s: max abs(q2_51 - q2_MuJoCo) (rad) up to t\n",
                "| q2d friction | " + " | ".join(f"{a:g} s" for a in r["times"]) + " |",
                "|---|" + "---|" * len(r["times"]),
            ]
            for name, e in r["laws"].items():
                lines.append(f"| {name} | " + " | ".join(f"{v:.2e}" for v in e.values()) + " |")
    return "\n".join(lines)


def ablation_table(out: Path) -> str:
    """The ablation of eq 51 (``ablation`` command), as the report shows it."""
    f = out / "ablation.json"
    if not f.exists():
        return ""
    from umsnn_mj.viz.report import ablation_lines

    return "\n".join(ablation_lines(json.loads(f.read_text())))
