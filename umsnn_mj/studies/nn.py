"""The NN claim: does chi_hat = W_hat^T phi(z) approximate chi(z)?

The paper (Sec. 4.1, Figs. 6-7) says the RBFNN approximates chi(z), the passive row of
eq (22). Our measure is the run metric ``nn_rel_error`` = RMS(chi - chi_hat) / RMS(chi)
over every control step. This module measures, along one run's trajectory:

* :func:`z_range`: the range the network's input z (eq 22) visits, and the per-dimension
  scaling that maps it onto [-1, 1] (``controller.rbf_offset``, ``controller.rbf_scale``);
* :func:`least_squares`: the best W in the span of phi: the offline least-squares fit of
  chi on phi along the same trajectory, free and inside the ball tr(W^T W) <= W_N;
* :func:`replay_law`: W_hat(t) of eq (40e) / (28), replayed from the logged phi and
  delta_n with the readable law's own step (W_hat is not logged; the replay reproduces
  the logged chi_hat, which checks it);
* :func:`alignment`: how the law's update W_hat_dot lines up with the descent direction
  of the approximation error, Upsilon phi (chi - chi_hat) (the negative gradient of
  (chi - chi_hat)^2 / 2 times Upsilon), step by step and integrated, and where the
  leakage balances the update (W_eq, the law's fixed point);
* :func:`gradient_law`: for contrast, a gradient law W_hat_dot = gamma phi (chi - chi_hat)
  on the same basis and trajectory (open loop: it needs the true chi, so it is a diagnosis,
  not a controller).

:func:`analyse` runs one configuration and returns all of it; :func:`plot_grid` draws the
nn_rel_error heat maps of a finished sweep (``examples/nn_grid.toml``). The command
``python -m umsnn_mj.studies.nn`` writes both, see :func:`main`.
"""

from __future__ import annotations

import dataclasses
import json
import math
from pathlib import Path

import numpy as np

from umsnn_mj.control import rbf
from umsnn_mj.control.adaptive import ControllerConfig

Z_NAMES = (
    "q1_tilde",
    "q2_tilde",
    "q1dot_tilde",
    "q2dot_tilde",
    "q1d",
    "q2d",
    "q1d_dot",
    "q2d_dot",
    "q1d_ddot",
    "q2d_ddot",
)  # eq (22) order


def z_array(topics: dict) -> np.ndarray:
    """z of eq (22) at every kept step, shape (N, 10), from a run's arrays (or a log's)."""
    E, R = topics["/errors"], topics["/reference"]
    return np.hstack([E["q_tilde"], E["qdot_tilde"], R["q_d"], R["qdot_d"], R["qddot_d"]])


def z_range(z: np.ndarray, *, floor: float = 1e-6, digits: int = 3) -> dict:
    """Per dimension: min, max, and the scaling onto [-1, 1] (offset = middle, scale =
    half-range, at least ``floor``; both rounded to ``digits`` significant digits so they
    can be written into a config)."""
    lo, hi = z.min(axis=0), z.max(axis=0)

    def sig(x):
        return float(f"{x:.{digits}g}")

    off = tuple(sig(x) for x in (lo + hi) / 2)
    sc = tuple(sig(max(x, floor)) for x in (hi - lo) / 2)
    return {"names": Z_NAMES, "min": lo.tolist(), "max": hi.tolist(), "offset": off, "scale": sc}


def basis_matrix(z: np.ndarray, c: ControllerConfig) -> np.ndarray:
    """phi(z) at every row of z for the layout of ``c``, exactly as the law computes it; (N, k)."""
    centres = rbf.centres(c.rbf_layout, c.n_nodes, c.rbf_span, seed=c.rbf_seed)
    s = rbf.scaled(z, np.asarray(c.rbf_offset), np.asarray(c.rbf_scale))
    out = np.empty((len(z), c.n_nodes))
    for a in range(0, len(z), 8192):  # in blocks: (block, k, 10) stays small
        d = s[a : a + 8192, None, :] - centres[None, :, :]
        out[a : a + 8192] = np.exp(-np.sum(d * d, axis=2) / (2.0 * c.rbf_width**2))
    return out


def rel_error(chi: np.ndarray, chi_hat: np.ndarray) -> float:
    """RMS(chi - chi_hat) / RMS(chi): the run metric nn_rel_error."""
    return float(np.sqrt(np.sum((chi - chi_hat) ** 2) / np.sum(chi**2)))


def least_squares(phi: np.ndarray, chi: np.ndarray, *, W_N: float | None = None) -> dict:
    """The best W in the span of phi along this trajectory: argmin sum (chi - phi W)^2,
    and, with ``W_N``, the best inside the ball tr(W^T W) <= W_N (ridge, its multiplier
    found by bisection). Returns W, its ratio and its tr(W^T W)."""
    U, S, Vt = np.linalg.svd(phi, full_matrices=False)
    b = U.T @ chi
    keep = S > S[0] * 1e-12  # the pseudo-inverse's cut, as lstsq's rcond

    def ridge(lam):
        f = np.where(keep, S / (S * S + lam), 0.0)
        return Vt.T @ (f * b)

    W = ridge(0.0)
    if W_N is not None and W @ W > W_N:
        lo, hi = 0.0, float(S[0] ** 2)
        while ridge(hi) @ ridge(hi) > W_N:
            hi *= 10.0
        for _ in range(200):
            mid = 0.5 * (lo + hi)
            if ridge(mid) @ ridge(mid) > W_N:
                lo = mid
            else:
                hi = mid
        W = ridge(hi)
    return {"W": W, "ratio": rel_error(chi, phi @ W), "w_norm2": float(W @ W)}


def _law(cfg):
    """The paper's readable controller for cfg (its W_hat_dot and W_hat_next are the law's)."""
    from umsnn_mj.plants import get_plant
    from umsnn_mj.sim.runner import build_controller

    law = build_controller(cfg)
    law.reset(get_plant(cfg.plant).nominal(cfg), cfg)
    return law.law


def replay_law(cfg, phi: np.ndarray, delta_n: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """W_hat before each step and the law's W_hat_dot at it, replayed with the readable law
    (eq 40e / 28 and its projection) from the phi and delta_n the run saw; (N, k) each.
    Valid for the full-rate arrays of a run of ``cfg`` (``simulate(cfg, keep=True)``)."""
    ctrl = _law(cfg)
    n, k = phi.shape
    W = np.empty((n, k))
    dW = np.empty((n, k))
    for i in range(n):
        W[i] = ctrl.state.W_hat
        dW[i] = ctrl.W_hat_dot(phi[i], float(delta_n[i]))
        ctrl.state.W_hat = ctrl.W_hat_next(dW[i])
    return W, dW


def alignment(phi, chi, chi_hat, dW, *, Upsilon: float, delta_n, beta: float) -> dict:
    """The law's update against the approximation error's descent direction.

    g_k = Upsilon phi_k (chi_k - chi_hat_k) is minus the gradient of (chi - chi_hat)^2 / 2 at
    step k (times Upsilon). Returns the mean cosine between dW_k and g_k over the steps where
    both are non-zero, the share of steps where it is positive, the cosine between the
    sums over the run (sum dW and sum g), and the law's leakage fixed point W_eq =
    sum phi delta_n / (beta sum |delta_n|) (Theorem 2's W_hat_dot = 0 without projection)
    with its ratio and the ratio of its best rescaling s W_eq."""
    g = Upsilon * phi * (chi - chi_hat)[:, None]
    nu, ng = np.linalg.norm(dW, axis=1), np.linalg.norm(g, axis=1)
    ok = (nu > 0) & (ng > 0)
    cos = np.sum(dW[ok] * g[ok], axis=1) / (nu[ok] * ng[ok])
    G, D = g.sum(axis=0), dW.sum(axis=0)
    out = {
        "cos_mean": float(cos.mean()) if ok.any() else None,
        "cos_positive_share": float(np.mean(cos > 0)) if ok.any() else None,
        "cos_integrated": float(G @ D / (np.linalg.norm(G) * np.linalg.norm(D)))
        if np.linalg.norm(G) > 0 and np.linalg.norm(D) > 0
        else None,
        "corr_delta_n_chi": float(np.corrcoef(delta_n, chi)[0, 1]),
    }
    if beta > 0:
        W_eq = (phi * delta_n[:, None]).sum(axis=0) / (beta * np.abs(delta_n).sum())
        h = phi @ W_eq
        s = float(h @ chi / (h @ h)) if h @ h > 0 else 0.0
        out.update(
            W_eq_ratio=rel_error(chi, h),
            W_eq_best_scale=s,
            W_eq_scaled_ratio=rel_error(chi, s * h),
            W_eq_norm2=float(W_eq @ W_eq),
        )
    return out


def nonnegative_floor(chi: np.ndarray) -> float:
    """The smallest ratio any chi_hat >= 0 can reach: RMS(min(chi, 0)) / RMS(chi).

    Why it matters: when delta_n >= 0 at every step (the passive link lags its reference and
    the law never corrects it), eq (40e) from W_hat(0) = 0 keeps every weight >= 0 (at
    W_i = 0, W_i_dot = Upsilon delta_n phi_i > 0; the leakage and the projection scale W_hat
    and the rescale keeps signs), so chi_hat = W_hat^T phi >= 0, whatever Upsilon, W_N, beta
    and the layout (phi > 0)."""
    return float(np.sqrt(np.sum(np.minimum(chi, 0.0) ** 2) / np.sum(chi**2)))


def sign_check(jobs) -> list[dict]:
    """For every job (a sweep's :func:`~umsnn_mj.studies.spec.expand`): its nn_rel_error, the
    share of steps with delta_n >= 0, min chi_hat, and the non-negative floor of its chi."""
    from umsnn_mj.sim.runner import simulate

    rows = []
    for job in jobs:
        r = simulate(job.config, keep=True)
        T = r.topics
        dn, chi, hat = T["/errors"]["delta"][:, 1], T["/nn"]["chi"], T["/nn"]["chi_hat"]
        c = job.config.controller
        rows.append(
            {
                "variant": job.variant,
                "Upsilon": c.Upsilon,
                "W_N": c.W_N,
                "beta": c.beta,
                "theorem": c.theorem,
                "projection": c.projection,
                "nn_rel_error": r.metrics["nn_rel_error"],
                "diverged": r.diverged,
                "delta_n_nonnegative_share": float(np.mean(dn >= 0)),
                "chi_hat_min": float(hat.min()),
                "chi_hat_max": float(hat.max()),
                "floor": nonnegative_floor(chi),
            }
        )
    return rows


def gradient_law(phi: np.ndarray, chi: np.ndarray, *, gain: float, dt: float, W_N: float | None = None) -> np.ndarray:
    """chi_hat along the trajectory under W_hat_dot = gain phi (chi - chi_hat) (Euler at dt,
    rescaled onto tr(W^T W) <= W_N if given), from W_hat(0) = 0: what learning chi would look
    like. Needs the true chi: a diagnosis only."""
    W = np.zeros(phi.shape[1])
    out = np.empty(len(chi))
    for i in range(len(chi)):
        out[i] = W @ phi[i]
        W = W + dt * gain * phi[i] * (chi[i] - out[i])
        if W_N is not None and W @ W > W_N:
            W *= math.sqrt(W_N / (W @ W))
    return out


def analyse(
    cfg, *, ls_balls=(1.0, 10.0, 100.0, 1e3, 1e4, 1e5), gradient_slow: float = 1e-3, keep_series: bool = False
) -> dict:
    """One run of ``cfg`` (full-rate arrays) and every measurement above, as plain numbers.

    The gradient law runs at gamma = 0.5 / (dt max |phi|^2) (a normalised, stable step: with
    so fast a gain chi_hat follows chi even where no fixed W fits, so it shows what feeding
    the error does, not what the basis can represent: that is the least-squares ratio) and
    at ``gradient_slow`` times that. ``keep_series`` adds t, chi, chi_hat and the fits'."""
    from umsnn_mj.sim.runner import simulate

    r = simulate(cfg, keep=True)
    T = r.topics
    c = cfg.controller
    dt = cfg.sim.control_period
    t, chi, chi_hat = T["/state"]["t"], T["/nn"]["chi"], T["/nn"]["chi_hat"]
    dn = T["/errors"]["delta"][:, 1]
    z = z_array(T)
    phi = basis_matrix(z, c)
    W, dW = replay_law(cfg, phi, dn)
    replayed = np.sum(W * phi, axis=1)
    ls = least_squares(phi, chi)
    balls = {str(b): least_squares(phi, chi, W_N=b)["ratio"] for b in ls_balls}
    gain = 0.5 / (dt * max(float(np.max(np.sum(phi * phi, axis=1))), 1e-300))
    grad_hat = gradient_law(phi, chi, gain=gain, dt=dt, W_N=c.W_N)
    slow_hat = gradient_law(phi, chi, gain=gain * gradient_slow, dt=dt, W_N=c.W_N)
    half = t >= t[-1] / 2
    snaps = np.linspace(0, len(t) - 1, 7).astype(int)
    # does W_hat(t) move towards a better fixed fit? the whole run's ratio of each snapshot
    along = {f"{t[i]:.4g}": rel_error(chi, phi @ W[i]) for i in snaps}
    # chi_hat's path into the plant: the same run without the network
    off = simulate(dataclasses.replace(cfg, controller=dataclasses.replace(c, use_nn=False)), keep=True)
    n = min(len(t), len(off.t))
    eta = T["/adaptation"]["eta"]
    small = np.nonzero(np.abs(eta) < 1e-2)[0]
    out = {
        "config": {
            "Upsilon": c.Upsilon,
            "W_N": c.W_N,
            "beta": c.beta,
            "theorem": c.theorem,
            "n_nodes": c.n_nodes,
            "rbf_layout": c.rbf_layout,
            "rbf_width": c.rbf_width,
            "rbf_span": c.rbf_span,
            "scaled": c.rbf_scale != (1.0,) * 10,
            "duration": cfg.sim.duration,
        },
        "metrics": {
            k: r.metrics.get(k)
            for k in ("nn_rel_error", "max_q1", "rms_q1", "max_q2", "tau_min", "tau_max", "diverged")
        },
        "chi_rms": float(np.sqrt(np.mean(chi**2))),
        "chi_hat_rms": float(np.sqrt(np.mean(chi_hat**2))),
        "replay_max_abs_diff": float(np.max(np.abs(replayed - chi_hat))),
        "w_norm_last": float(np.linalg.norm(W[-1])),  # before the last step
        "ratio_of_W_hat_t_over_the_run": along,
        "without_nn": {
            "max_abs_dq": float(np.max(np.abs(T["/state"]["q"][:n] - off.topics["/state"]["q"][:n]))),
            "max_abs_dtau": float(np.max(np.abs(T["/control"]["tau"][:n] - off.topics["/control"]["tau"][:n]))),
            "diverged": off.diverged,
        },
        "t_eta_below_1e-2": float(t[small[0]]) if len(small) else None,
        "delta_n_nonnegative_share": float(np.mean(dn >= 0)),
        "chi_hat_min": float(chi_hat.min()),
        "W_hat_min": float(W.min()),
        "ratio_floor_nonnegative": nonnegative_floor(chi),
        "eta_abs_max_after_10s": float(np.max(np.abs(T["/adaptation"]["eta"][t >= 10.0]))) if t[-1] >= 10.0 else None,
        "ls_ratio": ls["ratio"],
        "ls_w_norm2": ls["w_norm2"],
        "ls_ratio_in_ball": balls,
        "gradient_law": {
            "gain": gain,
            "ratio": rel_error(chi, grad_hat),
            "ratio_second_half": rel_error(chi[half], grad_hat[half]),
            "slow_gain": gain * gradient_slow,
            "slow_ratio": rel_error(chi, slow_hat),
            "slow_ratio_second_half": rel_error(chi[half], slow_hat[half]),
        },
        "alignment": alignment(phi, chi, chi_hat, dW, Upsilon=c.Upsilon, delta_n=dn, beta=c.beta),
    }
    if keep_series:
        out["series"] = {
            "t": t,
            "chi": chi,
            "chi_hat": chi_hat,
            "chi_ls": phi @ ls["W"],
            "chi_grad": grad_hat,
            "delta_n": dn,
        }
    return out


def claim_text(res: dict) -> str:
    """One line for the report's NN row from :func:`analyse`'s result."""
    m = res["metrics"]
    return (
        f"no: RMS(chi - chi_hat)/RMS(chi) = {m['nn_rel_error']:.3g}; delta_n >= 0 at "
        f"{100 * res['delta_n_nonnegative_share']:.4g} % of steps, so eq 40e keeps chi_hat >= 0 "
        f"and the ratio >= {res['ratio_floor_nonnegative']:.2f}; the best fixed W on the same "
        f"basis (least squares) reaches {res['ls_ratio']:.2g}"
    )


# --- figures -----------------------------------------------------------------------------------


def plot_grid(out_dir: str | Path, path: str | Path, *, metric: str = "nn_rel_error", target: float = 0.3) -> Path:
    """One heat map per variant of a finished 2-D sweep (Upsilon x W_N): ``metric`` on a log
    colour scale, cells at or below ``target`` outlined, diverged cells hatched."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    from matplotlib.colors import LogNorm

    from umsnn_mj.studies.sweep import read_manifest, result_rows

    man = read_manifest(out_dir)
    rows = result_rows(out_dir, man)
    ky, kx = man["grid"]
    variants = [v for v in man["variants"] if any(r["variant"] == v for r in rows)]
    ys = sorted({r[ky] for r in rows})
    xs = sorted({r[kx] for r in rows})
    vals = [r[metric] for r in rows if isinstance(r[metric], (int, float)) and r[metric] > 0]
    norm = LogNorm(min(min(vals), target), max(vals))
    fig, axes = plt.subplots(
        1, len(variants), figsize=(3.6 * len(variants) + 1.2, 3.8), squeeze=False, constrained_layout=True
    )
    for ax, v in zip(axes[0], variants):
        Z = np.full((len(ys), len(xs)), np.nan)
        for r in rows:
            if r["variant"] == v and isinstance(r[metric], (int, float)):
                Z[ys.index(r[ky]), xs.index(r[kx])] = r[metric]
        im = ax.imshow(Z, origin="lower", aspect="auto", cmap="viridis", norm=norm)
        for r in rows:
            if r["variant"] != v:
                continue
            a, b = ys.index(r[ky]), xs.index(r[kx])
            val = r[metric]
            if isinstance(val, (int, float)):
                ax.text(
                    b, a, f"{val:.2g}", ha="center", va="center", fontsize=6, color="w" if im.norm(val) < 0.6 else "k"
                )
                if val <= target:
                    ax.add_patch(plt.Rectangle((b - 0.5, a - 0.5), 1, 1, fill=False, ec="r", lw=1.5))
            if r["diverged"]:
                ax.add_patch(plt.Rectangle((b - 0.5, a - 0.5), 1, 1, fill=False, hatch="xx", edgecolor="r", lw=0))
        ax.set_xticks(range(len(xs)), [f"{x:g}" for x in xs], rotation=45, fontsize=7)
        ax.set_yticks(range(len(ys)), [f"{y:g}" for y in ys], fontsize=7)
        ax.set_xlabel(kx.split(".")[-1])
        ax.set_ylabel(ky.split(".")[-1])
        ax.set_title(v, fontsize=9)
    fig.colorbar(im, ax=axes[0].tolist(), shrink=0.85, label=f"{metric} (target <= {target:g})")
    fig.suptitle(f"{man['name']}: RMS(chi - chi_hat) / RMS(chi) over {man['spec'].get('duration', 0):g} s")
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=130)
    plt.close(fig)
    return path


def plot_series(res: dict, path: str | Path, *, title: str = "") -> Path:
    """chi, the law's chi_hat, the least-squares fit and the gradient law along one run
    (needs ``analyse(..., keep_series=True)``): the paper's Figs. 6-7, measured. Top: chi and
    the fits on phi; middle: chi and the law's chi_hat (own scale); bottom: |errors|, log."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    s = res["series"]
    t = s["t"]
    fig, axes = plt.subplots(3, 1, figsize=(8, 7.0), sharex=True, constrained_layout=True)
    ax = axes[0]
    ax.plot(t, s["chi"], "k", lw=1.0, label="chi (true model)")
    ax.plot(
        t,
        s["chi_ls"],
        "tab:blue",
        lw=0.8,
        ls="--",
        label=f"best fixed W on phi, least squares (ratio {res['ls_ratio']:.2g})",
    )
    ax.plot(
        t,
        s["chi_grad"],
        "tab:green",
        lw=0.8,
        ls=":",
        label=f"gradient law gamma phi (chi - chi_hat) (ratio {res['gradient_law']['ratio']:.2g})",
    )
    lim = 1.5 * np.max(np.abs(s["chi"]))
    ax.set_ylim(-lim, lim)
    ax.set_ylabel("N m")
    ax.legend(fontsize=7, loc="upper left")
    ax.set_title(title or "chi(z) and its estimates", fontsize=9)
    ax = axes[1]
    ax.plot(t, s["chi"], "k", lw=1.0, label="chi")
    ax.plot(
        t,
        s["chi_hat"],
        "tab:red",
        lw=1.0,
        label=f"chi_hat = W_hat^T phi, W_hat of eq 40e (ratio {res['metrics']['nn_rel_error']:.3g})",
    )
    ax.set_ylabel("N m")
    ax.legend(fontsize=7, loc="upper left")
    ax = axes[2]
    floor = 1e-6
    ax.semilogy(t, np.abs(s["chi"] - s["chi_hat"]) + floor, "tab:red", lw=0.6, label="|chi - chi_hat| (eq 40e)")
    ax.semilogy(t, np.abs(s["chi"] - s["chi_ls"]) + floor, "tab:blue", lw=0.6, label="|chi - least squares|")
    ax.semilogy(t, np.abs(s["chi"]) + floor, "k", lw=0.6, alpha=0.5, label="|chi|")
    ax.set_xlabel("t (s)")
    ax.set_ylabel("N m")
    ax.legend(fontsize=7, loc="lower right")
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=130)
    plt.close(fig)
    return path


def _jsonable(x):
    if isinstance(x, dict):
        return {k: _jsonable(v) for k, v in x.items() if k != "series"}
    if isinstance(x, (list, tuple)):
        return [_jsonable(v) for v in x]
    if isinstance(x, np.ndarray):
        return x.tolist()
    if isinstance(x, (np.floating, np.integer)):
        return x.item()
    return x


def main(argv=None) -> int:
    """``python -m umsnn_mj.studies.nn [--sweep runs/sweeps/nn-grid] [--out DIR] [--set k=v ...]``:
    analyse the default arm (and each --layout variant of examples/nn_grid.toml), write
    nn_analysis.json and the figures into DIR; with --sweep also the heat map."""
    import argparse

    from umsnn_mj.sim.config import apply_overrides
    from umsnn_mj.studies.spec import expand, load_spec

    ap = argparse.ArgumentParser(prog="python -m umsnn_mj.studies.nn")
    ap.add_argument("--out", default="runs/nn")
    ap.add_argument("--sweep", default=None, help="a finished sweep folder (examples/nn_grid.toml)")
    ap.add_argument("--spec", default="examples/nn_grid.toml", help="its spec (for the layouts)")
    ap.add_argument("--set", nargs="*", default=[], help="overrides for every analysed run")
    ap.add_argument(
        "--upsilon",
        type=float,
        nargs="*",
        default=[0.005, 50.0],
        help="Upsilon values (at W_N = 10) analysed per layout; none: heat map only",
    )
    ap.add_argument(
        "--sign-check",
        action="store_true",
        help="run every job of --spec and write sign_check.json (delta_n >= 0, chi_hat >= 0)",
    )
    a = ap.parse_args(argv)
    out = Path(a.out)
    out.mkdir(parents=True, exist_ok=True)
    spec = load_spec(a.spec)
    results = {}
    for job in expand(spec):
        v = job.variant
        cfg = job.config
        if cfg.controller.W_N != 10.0 or cfg.controller.Upsilon not in a.upsilon:
            continue
        cfg = apply_overrides(cfg, a.set)
        res = analyse(cfg, keep_series=True)
        name = f"{v}_U{cfg.controller.Upsilon:g}"
        results[name] = _jsonable(res)
        plot_series(
            res,
            out / f"chi_{name}.png",
            title=f"{v}, Upsilon = {cfg.controller.Upsilon:g}, W_N = {cfg.controller.W_N:g}, {cfg.sim.duration:g} s",
        )
        print(name, json.dumps({k: results[name][k] for k in ("metrics", "ls_ratio", "gradient_law")}))
    if results:
        (out / "nn_analysis.json").write_text(json.dumps(results, indent=2))
    if a.sign_check:
        rows = sign_check([dataclasses.replace(j, config=apply_overrides(j.config, a.set)) for j in expand(spec)])
        (out / "sign_check.json").write_text(json.dumps(rows, indent=1))
        print(
            f"sign check: {len(rows)} runs; delta_n >= 0 share min "
            f"{min(r['delta_n_nonnegative_share'] for r in rows):.6f}; chi_hat min "
            f"{min(r['chi_hat_min'] for r in rows):.3g}; nn_rel_error min "
            f"{min(r['nn_rel_error'] for r in rows):.4g}; floor {max(r['floor'] for r in rows):.4f}"
        )
    if a.sweep:
        print(plot_grid(a.sweep, out / "nn_grid_heatmap.png"))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
