"""Sweep specs: a TOML file that says which rollouts to run and what to keep.

Schema (every table and field is optional unless marked *required*; unknown
tables or fields are errors)::

    name     = "gain-grid"        # label of the study (default: the file name)
    plant    = "manipulator"      # *required*: manipulator | vibro-cart
    preset   = "default"          # the preset every rollout starts from
    duration = 20.0               # s of simulated time (= sim.duration)
    metrics  = ["rms_q1", "max_q2", "tau_min", "tau_max"]   # kept in results (default: all)
    objective = "rms_q2"          # metric the summary ranks candidates by, lowest first
                                  # (default: the first of metrics)
    logs     = false              # true: one MCAP log per rollout in <out>/logs/<key>.mcap
    out      = "runs/sweeps/gain-grid" # results folder, relative to the working directory
                                  # (default: runs/sweeps/<name>; --out overrides)

    [base]                        # overrides applied to every rollout: any key that
    "sim.settle_time" = 4.0       # `umsnn-mj run --set` takes (params.*, controller.*,
    controller.sign_eps = 0.05    # baseline.*, reference.*, sim.*, model_error_pct.*,
    q0 = [0.09, -0.09]            # law, seed, q0, qd0); dotted keys may be quoted or not

    [grid]                        # cartesian product, in the order written
    "controller.K1" = [1.0, 2.0, 4.0]
    "controller.K2" = [2.5, 5.0, 10.0]

    [random]                      # n independent draws; draw j uses
    n = 16                        # numpy.random.default_rng([seed, 0, j])
    seed = 0
    "controller.K3" = { low = 5.0, high = 40.0 }              # uniform
    "controller.Gamma" = { low = 0.5, high = 16.0, log = true }  # log-uniform
    "controller.n_nodes" = { low = 5, high = 15 }             # integers low..high inclusive
    "controller.sign" = { choices = ["sgn", "tanh"] }
    "controller.eta0" = { mean = 0.5, sigma = 0.1 }           # normal

    [monte_carlo]                 # n draws of model error, applied to the MuJoCo model only
    n = 32                        # (model_error_pct.<field>: the controller keeps the nominal
    seed = 1                      # values); draw i uses numpy.random.default_rng([seed, 1, i])
    m2  = { pct = 20 }            # uniform in [-20, +20] %
    lc2 = { sigma = 5 }           # normal, sigma in %, mean 0 (or mean = ...)
    c1  = { low = 0, high = 50 }  # uniform in [0, 50] %

    [[variants]]                  # named override sets (default: one variant "base")
    name = "paper"                # *required*, unique
    [[variants]]
    name = "pd"
    law = "pd"                    # any override key, as in [base]
    [[variants]]
    name = "theorem1"
    preset = "theorem1"           # a variant may start from another preset
    [[variants]]
    name = "no-nn"
    controller.use_nn = false

Metrics (from :func:`umsnn_mj.sim.metrics.compute_metrics`; errors after sim.settle_time):
manipulator rms_q1, rms_q2, max_q1, max_q2, iae_q1, iae_q2, settling_time_q1,
settling_time_q2, tau_min, tau_max, tau_total_variation, t_end, t_diverged, n_steps;
vibro-cart the same with theta, x for q1, q2, plus cart_displacement, cart_mean_speed,
cart_cycles and cart_travel_cycle_mean/min/max/spread (per complete reference cycle).
In [random] and [monte_carlo], ``n`` and ``seed`` are the sampler's (a rollout's own
``seed`` can be set in [base], [grid] or a variant). Random integers: low and high both
integers. Vector fields (q0, controller.Lambda): grid values are lists, random low/high
may be lists (elementwise uniform).

Rollouts: every variant x every grid point x every random draw x every Monte-Carlo
draw, in that nesting (variants outermost, Monte-Carlo innermost); the Monte-Carlo
draw i is the same for every variant and gain (common random numbers). Each
rollout's config is the preset, then [base], then the variant, then the grid
point, then the draws. A key may vary in only one of [grid], [random],
[monte_carlo] and the variants. Every resolved config is built (and so checked)
before the first rollout starts; any problem raises :class:`ConfigError` with one
line naming the file and the field.

Results (see :mod:`umsnn_mj.studies.sweep`): ``<out>/results.csv`` with one row per
rollout in that order: index, variant, the varying keys (their resolved values),
random_draw / mc_draw (when drawn), seed, key (sha256 of the resolved config's non-default
fields), diverged,
reason, the kept metrics, wall_time_s.
"""

from __future__ import annotations

import dataclasses
import itertools
import json
import math
import tomllib
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from umsnn_mj.errors import ConfigError

TOP_FIELDS = (
    "name",
    "plant",
    "preset",
    "duration",
    "metrics",
    "objective",
    "logs",
    "out",
    "base",
    "grid",
    "random",
    "monte_carlo",
    "variants",
)
SECTIONS = ("params", "controller", "baseline", "reference", "sim", "log", "perturb", "model_error_pct")
DIST_FIELDS = ("low", "high", "log", "choices", "mean", "sigma")
MC_DIST_FIELDS = DIST_FIELDS + ("pct",)
MAX_ROWS = 1_000_000  # rollouts one spec may expand to (checked before any config is built)
RANDOM_TAG, MC_TAG = 0, 1  # second word of the draw seed, so [random] and [monte_carlo] differ


@dataclass(frozen=True)
class Dist:
    """One random quantity: uniform (low, high), log-uniform, integers, choices or normal."""

    kind: str  # "uniform" | "loguniform" | "integers" | "choices" | "normal"
    low: Any = None
    high: Any = None
    choices: tuple = ()
    mean: float = 0.0
    sigma: float = 0.0

    def sample(self, rng: np.random.Generator):
        if self.kind == "uniform":
            v = rng.uniform(self.low, self.high)
        elif self.kind == "loguniform":
            v = np.exp(rng.uniform(np.log(self.low), np.log(self.high)))
        elif self.kind == "integers":
            return int(rng.integers(self.low, self.high, endpoint=True))
        elif self.kind == "choices":
            return self.choices[int(rng.integers(len(self.choices)))]
        else:
            v = rng.normal(self.mean, self.sigma)
        return np.asarray(v).tolist()  # a float, or a list for vector-valued low/high


@dataclass(frozen=True)
class Draws:
    """[random] or [monte_carlo]: ``n`` draws of ``dists`` (config key -> Dist)."""

    n: int
    seed: int
    dists: dict  # override key -> Dist, in the order written
    tag: int

    def draw(self, i: int) -> dict:
        rng = np.random.default_rng([self.seed, self.tag, i])
        return {k: d.sample(rng) for k, d in self.dists.items()}


@dataclass(frozen=True)
class Variant:
    name: str
    preset: str | None = None
    overrides: dict = field(default_factory=dict)


@dataclass(frozen=True)
class Spec:
    """A parsed and checked sweep spec (see the module docstring for the TOML schema)."""

    plant: str
    name: str
    source: str  # where it came from, for error messages
    preset: str = "default"
    duration: float | None = None
    base: dict = field(default_factory=dict)
    grid: dict = field(default_factory=dict)  # key -> list of values
    random: Draws | None = None
    monte_carlo: Draws | None = None
    variants: tuple = (Variant("base"),)
    metrics: tuple = ()
    objective: str = ""
    logs: bool = False
    out: Path = Path("runs/sweeps")
    raw: dict = field(default_factory=dict)  # the TOML as parsed (after changes)
    _jobs: list | None = field(default=None, compare=False, repr=False)  # expand()'s result

    @property
    def varying(self) -> list[str]:
        """Override keys that differ between rollouts: the results' parameter columns."""
        keys = list(self.grid)
        for d in (self.random, self.monte_carlo):
            if d is not None:
                keys += [k for k in d.dists if k not in keys]
        for v in self.variants:
            keys += [k for k in v.overrides if k not in keys]
        return keys


@dataclass(frozen=True)
class Job:
    """One rollout of a sweep, in expansion order."""

    index: int
    key: str  # config_key(config): sha256 of the version and the config's non-default fields
    variant: str
    params: dict  # varying key -> resolved value (JSON types)
    random_draw: int | None
    mc_draw: int | None
    config: Any  # RunConfig


# --- metrics ---------------------------------------------------------------------------------


def known_metrics(plant: str) -> tuple[str, ...]:
    """Metric names of :func:`umsnn_mj.sim.metrics.compute_metrics` for ``plant``, errors first."""
    from umsnn_mj.plants import get_plant
    from umsnn_mj.sim.metrics import compute_metrics

    n = 3
    topics = {
        "/state": {"t": np.arange(n) * 0.1, "q": np.zeros((n, 2))},
        "/errors": {"q_tilde": np.zeros((n, 2))},
        "/control": {"tau": np.zeros(n)},
    }
    names = [
        k
        for k in compute_metrics(
            topics,
            plant=plant,
            settle_time=0.0,
            band=1.0,
            tau_alarm=1.0,
            cycle=1.0 if get_plant(plant).cyclic else None,
        )
        if k not in ("diverged", "settle_time", "band")
    ]
    order = ("rms_", "max_", "iae_", "settling_time_", "tau_", "cart_", "t_", "n_")
    return tuple(sorted(names, key=lambda k: next(i for i, p in enumerate(order + ("",)) if k.startswith(p))))


# --- parsing ---------------------------------------------------------------------------------


def _err(source: str, where: str, msg: str) -> ConfigError:
    return ConfigError(f"{source}: {where}: {msg}".replace("\n", " "))


def _is_num(v) -> bool:
    return isinstance(v, (int, float)) and not isinstance(v, bool) and math.isfinite(v)


def _flatten(tbl: dict, where: str, source: str) -> dict:
    """``{"controller": {"K1": v}}`` (TOML dotted keys) and ``{"controller.K1": v}`` -> the latter."""
    out: dict = {}
    for k, v in tbl.items():
        if k in SECTIONS and isinstance(v, dict):
            items = [(f"{k}.{k2}", v2) for k2, v2 in v.items()]
        else:
            items = [(k, v)]
        for kk, vv in items:
            if kk in out:
                raise _err(source, f"{where}.{kk}", "given twice")
            out[kk] = vv
    return out


def _check_key(base_cfg, key: str, value, where: str, source: str):
    """Apply one override to the base config; a bad key or value fails here, naming ``where``."""
    from umsnn_mj.sim.config import apply_overrides

    if key.split(".")[0] == "model_error_pct" and isinstance(value, bool):
        raise _err(source, where, f"{key} = {value!r}: a number")
    try:
        return apply_overrides(base_cfg, {key: value})
    except ConfigError as exc:
        raise _err(source, where, str(exc)) from None


def _parse_dist(d, where: str, source: str, *, mc: bool) -> Dist:
    allowed = MC_DIST_FIELDS if mc else DIST_FIELDS
    if not isinstance(d, dict):
        forms = "{pct = 20}, {low, high}, {sigma}" if mc else "{low, high}, {choices}, {mean, sigma}"
        raise _err(source, where, f"expected a table such as {forms}, got {d!r}")
    for k in d:
        if k not in allowed:
            raise _err(source, f"{where}.{k}", f"unknown field; allowed {', '.join(allowed)}")
    forms = [
        f
        for f, keys in (
            ("pct", ("pct",)),
            ("range", ("low", "high")),
            ("choices", ("choices",)),
            ("normal", ("sigma",)),
        )
        if any(x in d for x in keys)
    ]
    if len(forms) != 1:
        raise _err(
            source,
            where,
            "give exactly one of pct, low/high, choices, sigma"
            if mc
            else "give exactly one of low/high, choices, sigma",
        )
    form = forms[0]
    if "log" in d and form != "range":
        raise _err(source, f"{where}.log", "only with low/high")
    if "mean" in d and form != "normal":
        raise _err(source, f"{where}.mean", "only with sigma")
    if form == "pct":
        p = d["pct"]
        if not _is_num(p):
            raise _err(source, f"{where}.pct", f"expected a number, got {p!r}")
        if not 0 < p < 100:
            raise _err(source, f"{where}.pct", f"{p!r}: empty or too wide range; need 0 < pct < 100")
        return Dist("uniform", low=-float(p), high=float(p))
    if form == "choices":
        c = d["choices"]
        if not isinstance(c, list):
            raise _err(source, f"{where}.choices", f"expected a list, got {c!r}")
        if not c:
            raise _err(source, f"{where}.choices", "empty list")
        return Dist("choices", choices=tuple(c))
    if form == "normal":
        s, m = d["sigma"], d.get("mean", 0.0)
        for nm, v in (("sigma", s), ("mean", m)):
            if not _is_num(v):
                raise _err(source, f"{where}.{nm}", f"expected a number, got {v!r}")
        if s <= 0:
            raise _err(source, f"{where}.sigma", f"{s!r}: must be > 0")
        return Dist("normal", mean=float(m), sigma=float(s))
    if "low" not in d or "high" not in d:
        raise _err(source, f"{where}.{'high' if 'low' in d else 'low'}", "missing (low and high go together)")
    lo, hi = d["low"], d["high"]
    log = d.get("log", False)
    if not isinstance(log, bool):
        raise _err(source, f"{where}.log", f"expected true or false, got {log!r}")
    if isinstance(lo, list) or isinstance(hi, list):  # vector-valued, e.g. q0 or controller.Lambda
        if not (
            isinstance(lo, list)
            and isinstance(hi, list)
            and len(lo) == len(hi)
            and lo
            and all(_is_num(x) for x in lo + hi)
        ):
            raise _err(source, where, "low and high must be numbers or lists of numbers of one length")
        if not all(a < b for a, b in zip(lo, hi)):
            raise _err(source, where, f"empty range: low {lo!r} must be < high {hi!r} elementwise")
        if log and not all(a > 0 for a in lo):
            raise _err(source, f"{where}.low", "log = true needs low > 0")
        return Dist("loguniform" if log else "uniform", low=tuple(map(float, lo)), high=tuple(map(float, hi)))
    for nm, v in (("low", lo), ("high", hi)):
        if not _is_num(v):
            raise _err(source, f"{where}.{nm}", f"expected a number, got {v!r}")
    if not lo < hi:
        raise _err(source, where, f"empty range: low = {lo!r} must be < high = {hi!r}")
    if log:
        if lo <= 0:
            raise _err(source, f"{where}.low", "log = true needs low > 0")
        return Dist("loguniform", low=float(lo), high=float(hi))
    if isinstance(lo, int) and isinstance(hi, int) and not mc:
        return Dist("integers", low=lo, high=hi)
    return Dist("uniform", low=float(lo), high=float(hi))


def _parse_int(v, where, source, *, minimum):
    if not (isinstance(v, int) and not isinstance(v, bool)):
        raise _err(source, where, f"expected an integer, got {v!r}")
    if v < minimum:
        raise _err(source, where, f"{v!r}: must be >= {minimum}")
    return v


def _parse_draws(tbl, where: str, source: str, *, base_cfg, mc: bool) -> Draws:
    if not isinstance(tbl, dict):
        raise _err(source, where, f"expected a table, got {tbl!r}")
    if "n" not in tbl:
        raise _err(source, f"{where}.n", "missing (number of draws)")
    n = _parse_int(tbl["n"], f"{where}.n", source, minimum=1)
    seed = _parse_int(tbl.get("seed", 0), f"{where}.seed", source, minimum=0)
    rest = {k: v for k, v in tbl.items() if k not in ("n", "seed")}
    if mc:
        allowed = _error_fields(base_cfg)
        dists = {}
        for k, v in rest.items():
            if k == "model_error_pct" and isinstance(v, dict):
                items = v.items()
            else:
                items = [(k.removeprefix("model_error_pct."), v)]
            for f, d in items:
                w = f"{where}.{f}"
                if f not in allowed:
                    raise _err(source, w, f"not a model parameter of {base_cfg.plant}; allowed {', '.join(allowed)}")
                key = f"model_error_pct.{f}"
                if key in dists:
                    raise _err(source, w, "given twice")
                dists[key] = _parse_dist(d, w, source, mc=True)
    else:
        flat = _flatten(rest, where, source)
        dists = {k: _parse_dist(v, f"{where}.{k}", source, mc=False) for k, v in flat.items()}
    if not dists:
        raise _err(
            source,
            where,
            "no parameters to draw (add e.g. m2 = { pct = 20 })"
            if mc
            else 'no parameters to draw (add e.g. "controller.K1" = { low = 1, high = 4 })',
        )
    return Draws(n=n, seed=seed, dists=dists, tag=MC_TAG if mc else RANDOM_TAG)


def _error_fields(cfg) -> tuple[str, ...]:
    return tuple(f.name for f in dataclasses.fields(type(cfg.params)) if f.type in ("float", float))


def _set_path(raw: dict, path: str, value) -> None:
    d = raw
    parts = path.split(".")
    for p in parts[:-1]:
        d = d.setdefault(p, {})
        if not isinstance(d, dict):
            raise ConfigError(f"spec change {path!r}: {p} is not a table")
    d[parts[-1]] = value


def load_spec(path: str | Path, *, changes: dict | None = None) -> Spec:
    """Read and check a TOML spec. ``changes`` sets spec fields before checking, by dotted path
    (``{"duration": 0.3, "monte_carlo.n": 4, "out": "/tmp/x"}``)."""
    path = Path(path)
    try:
        text = path.read_text(encoding="utf-8")
    except OSError as exc:
        raise ConfigError(f"cannot read spec {path}: {exc.strerror or exc}") from None
    except UnicodeDecodeError as exc:
        raise ConfigError(f"spec {path} is not UTF-8 text (byte {exc.start}): save it as UTF-8 TOML") from None
    return parse_spec(text, source=path.name, default_name=path.stem, changes=changes)


def parse_spec(
    text_or_dict: str | dict, *, source: str = "spec", default_name: str = "sweep", changes: dict | None = None
) -> Spec:
    """Parse and check a spec given as TOML text or as the dict tomllib would return."""
    if isinstance(text_or_dict, str):
        try:
            raw = tomllib.loads(text_or_dict)
        except tomllib.TOMLDecodeError as exc:
            raise ConfigError(f"{source}: not valid TOML: {exc}".replace("\n", " ")) from None
    else:
        import copy

        raw = copy.deepcopy(text_or_dict)
    for k, v in (changes or {}).items():
        _set_path(raw, k, v)
    spec = _parse(raw, source, default_name)
    object.__setattr__(spec, "_jobs", expand(spec))  # every config built now: bad values fail
    return spec  # before any rollout


def _parse(raw: dict, source: str, default_name: str) -> Spec:
    from umsnn_mj.sim.config import apply_overrides
    from umsnn_mj.sim.presets import get_preset

    for k in raw:
        if k not in TOP_FIELDS:
            raise _err(source, k, f"unknown field; allowed {', '.join(TOP_FIELDS)}")

    def get_str(k, default=None, required=False):
        if k not in raw:
            if required:
                raise _err(source, k, "missing")
            return default
        v = raw[k]
        if not isinstance(v, str) or not v:
            raise _err(source, k, f"expected a non-empty string, got {v!r}")
        return v

    plant = get_str("plant", required=True)
    preset = get_str("preset", "default")
    name = get_str("name", default_name)
    try:
        base_cfg = get_preset(plant, preset)
    except ConfigError as exc:
        raise _err(source, "plant" if "plant" in str(exc) else "preset", str(exc)) from None

    duration = raw.get("duration")
    if duration is not None:
        if not _is_num(duration) or duration <= 0:
            raise _err(source, "duration", f"expected a number > 0 (seconds), got {duration!r}")
        duration = float(duration)

    def get_table(k):
        v = raw.get(k, {})
        if not isinstance(v, dict):
            raise _err(source, k, f"expected a table, got {v!r}")
        return v

    base = _flatten(get_table("base"), "base", source)
    if duration is not None and "sim.duration" in base:
        raise _err(source, "base.sim.duration", "given twice (also as duration)")
    if duration is not None:
        base["sim.duration"] = duration
    for k, v in base.items():
        _check_key(base_cfg, k, v, f"base.{k}", source)
    try:
        base_cfg = apply_overrides(base_cfg, base) if base else base_cfg
    except ConfigError as exc:
        raise _err(source, "base", str(exc)) from None

    grid = _flatten(get_table("grid"), "grid", source)
    for k, vals in grid.items():
        w = f"grid.{k}"
        if not isinstance(vals, list):
            raise _err(source, w, f"expected a list of values, got {vals!r}")
        if not vals:
            raise _err(source, w, "empty list")
        seen = []
        for i, v in enumerate(vals):
            c = _check_key(base_cfg, k, v, f"{w}[{i}]", source)
            r = _resolved(c, k)
            if r in seen:
                raise _err(source, f"{w}[{i}]", f"duplicate value {v!r}")
            seen.append(r)

    rnd = _parse_draws(raw["random"], "random", source, base_cfg=base_cfg, mc=False) if "random" in raw else None
    mc = (
        _parse_draws(raw["monte_carlo"], "monte_carlo", source, base_cfg=base_cfg, mc=True)
        if "monte_carlo" in raw
        else None
    )
    if rnd is not None:
        for k in rnd.dists:
            _check_key(base_cfg, k, rnd.draw(0)[k], f"random.{k}", source)

    variants = raw.get("variants", [{"name": "base"}])
    if not isinstance(variants, list) or not all(isinstance(v, dict) for v in variants):
        raise _err(source, "variants", "expected [[variants]] tables")
    if not variants:
        raise _err(source, "variants", "empty list")
    vs, names = [], set()
    for i, v in enumerate(variants):
        w = f"variants[{i}]"
        vname = v.get("name")
        if not isinstance(vname, str) or not vname:
            raise _err(source, f"{w}.name", f"expected a non-empty string, got {vname!r}")
        if vname in names:
            raise _err(source, f"{w}.name", f"duplicate variant name {vname!r}")
        names.add(vname)
        w = f"variants.{vname}"
        vpreset = v.get("preset")
        vbase = base_cfg
        if vpreset is not None:
            if not isinstance(vpreset, str):
                raise _err(source, f"{w}.preset", f"expected a string, got {vpreset!r}")
            try:
                vbase = get_preset(plant, vpreset)
                vbase = apply_overrides(vbase, base) if base else vbase
            except ConfigError as exc:
                raise _err(source, f"{w}.preset", str(exc)) from None
        ov = _flatten({k: x for k, x in v.items() if k not in ("name", "preset")}, w, source)
        if "law" in ov:  # the variant's law first: its law.<name> keys are checked against it
            vbase = _check_key(vbase, "law", ov["law"], f"{w}.law", source)
        for k, x in ov.items():
            _check_key(vbase, k, x, f"{w}.{k}", source)
        vs.append(Variant(vname, vpreset, ov))

    # a key varies in one place only
    owners: dict[str, str] = {}
    for where, keys in (("grid", grid), ("random", rnd.dists if rnd else {}), ("monte_carlo", mc.dists if mc else {})):
        for k in keys:
            if k in owners:
                raise _err(source, f"{where}.{k}", f"also varied in [{owners[k]}]")
            owners[k] = where
    for v in vs:
        for k in v.overrides:
            if k in owners:
                raise _err(source, f"variants.{v.name}.{k}", f"also varied in [{owners[k]}]")

    known = known_metrics(plant)
    metrics = raw.get("metrics", list(known))
    if not isinstance(metrics, list):
        raise _err(source, "metrics", f"expected a list of metric names, got {metrics!r}")
    if not metrics:
        raise _err(source, "metrics", "empty list")
    for i, m in enumerate(metrics):
        if m not in known:
            raise _err(source, f"metrics[{i}]", f"unknown metric {m!r}; allowed {', '.join(known)}")
        if metrics.index(m) != i:
            raise _err(source, f"metrics[{i}]", f"duplicate metric {m!r}")
    objective = raw.get("objective", metrics[0])
    if not isinstance(objective, str) or objective not in known:
        raise _err(source, "objective", f"unknown metric {objective!r}; allowed {', '.join(known)}")
    if objective not in metrics:
        metrics = metrics + [objective]
    logs = raw.get("logs", False)
    if not isinstance(logs, bool):
        raise _err(source, "logs", f"expected true or false, got {logs!r}")
    out = raw.get("out", f"runs/sweeps/{name}")
    if not isinstance(out, str) or not out:
        raise _err(source, "out", f"expected a path string, got {out!r}")
    return Spec(
        plant=plant,
        name=name,
        source=source,
        preset=preset,
        duration=duration,
        base=base,
        grid=grid,
        random=rnd,
        monte_carlo=mc,
        variants=tuple(vs),
        metrics=tuple(metrics),
        objective=objective,
        logs=logs,
        out=Path(out),
        raw=raw,
    )


# --- expansion -------------------------------------------------------------------------------


def _resolved(cfg, key: str):
    """The value of override ``key`` in the resolved config (JSON types)."""
    d = cfg.to_dict()
    parts = key.split(".")
    if parts[0] == "model_error_pct":
        return d["model_error_pct"].get(parts[1], 0.0)
    for p in parts:
        d = d[p]
    return d


def config_key(cfg) -> str:
    """The rollout's key: sha256 of the package version and the resolved config's fields that
    differ from their dataclass defaults (JSON). A field added to the config later, at a
    default that keeps the old behaviour, leaves the keys of earlier rollouts as they were."""
    import hashlib

    import umsnn_mj

    text = json.dumps(_non_default(cfg), sort_keys=True)
    # the package version is part of the key: a rerun after a release recomputes
    return hashlib.sha256(f"umsnn_mj {umsnn_mj.__version__}\n{text}".encode()).hexdigest()


def _non_default(obj):
    """The fields of a (nested) config dataclass whose values differ from the field's default."""
    out = {}
    for f in dataclasses.fields(obj):
        v = getattr(obj, f.name)
        if dataclasses.is_dataclass(v):
            sub = _non_default(v)
            if sub or type(v) is not _default_type(f):
                out[f.name] = {"__type__": type(v).__name__, **sub}
            continue
        default = (
            f.default
            if f.default is not dataclasses.MISSING
            else (f.default_factory() if f.default_factory is not dataclasses.MISSING else dataclasses.MISSING)
        )
        if default is dataclasses.MISSING or v != default:
            out[f.name] = _jsonable(v)
    return out


def _default_type(f):
    if f.default_factory is not dataclasses.MISSING:
        return type(f.default_factory())
    return type(f.default)


def _jsonable(v):
    if isinstance(v, (tuple, list)):
        return [_jsonable(x) for x in v]
    if isinstance(v, dict):
        return {str(k): _jsonable(x) for k, x in v.items()}
    if isinstance(v, (np.floating, np.integer)):
        return v.item()
    return v


def n_rollouts(spec: Spec) -> int:
    n = len(spec.variants)
    for vals in spec.grid.values():
        n *= len(vals)
    for d in (spec.random, spec.monte_carlo):
        if d is not None:
            n *= d.n
    return n


def expand(spec: Spec) -> list[Job]:
    """Every rollout of ``spec`` in a fixed order, each with its resolved, checked config."""
    from umsnn_mj.sim.config import apply_overrides
    from umsnn_mj.sim.presets import get_preset

    if spec._jobs is not None:
        return list(spec._jobs)
    grid_keys = list(spec.grid)
    n_rows = (
        len(spec.variants)
        * math.prod(len(spec.grid[k]) for k in grid_keys)
        * (spec.random.n if spec.random else 1)
        * (spec.monte_carlo.n if spec.monte_carlo else 1)
    )
    if n_rows > MAX_ROWS:
        raise ConfigError(
            f"{spec.source}: the spec expands to {n_rows} rollouts, more than the "
            f"limit of {MAX_ROWS}: use fewer grid values, draws or variants (or "
            "split it into several specs)"
        )
    points = list(itertools.product(*(spec.grid[k] for k in grid_keys)))
    rnd = [(j, spec.random.draw(j)) for j in range(spec.random.n)] if spec.random else [(None, {})]
    mc = [(i, spec.monte_carlo.draw(i)) for i in range(spec.monte_carlo.n)] if spec.monte_carlo else [(None, {})]
    varying = spec.varying
    jobs: list[Job] = []
    for v in spec.variants:
        base = get_preset(spec.plant, v.preset or spec.preset)
        for point in points:
            fixed = {**spec.base, **v.overrides, **dict(zip(grid_keys, point))}
            try:
                cfg_point = apply_overrides(base, fixed) if fixed else base
            except ConfigError:
                cfg_point = None  # reported below with the rollout's values
            for j, rv in rnd:
                for i, mv in mc:
                    try:  # the same as apply_overrides(base, {**fixed, **rv, **mv}), faster
                        if cfg_point is None:
                            apply_overrides(base, fixed)
                        cfg = apply_overrides(cfg_point, {**rv, **mv}) if rv or mv else cfg_point
                    except ConfigError as exc:
                        where = ", ".join(
                            [f"variant {v.name}"]
                            + [f"{k}={x!r}" for k, x in {**dict(zip(grid_keys, point)), **rv, **mv}.items()]
                        )
                        raise _err(spec.source, f"rollout {len(jobs)} ({where})", str(exc)) from None
                    d = cfg.to_dict()
                    params = {}
                    for k in varying:
                        parts = k.split(".")
                        x = d
                        if parts[0] == "model_error_pct":
                            x = d["model_error_pct"].get(parts[1], 0.0)
                        elif parts[0] == "law" and len(parts) == 2:  # the run's law's parameter
                            from umsnn_mj.control.registry import resolve_law

                            x = getattr(resolve_law(cfg.law).params(cfg), parts[1], None)
                        else:
                            for p in parts:
                                x = x[p]
                        params[k] = x
                    jobs.append(
                        Job(
                            index=len(jobs),
                            key=config_key(cfg),
                            variant=v.name,
                            params=params,
                            random_draw=j,
                            mc_draw=i,
                            config=cfg,
                        )
                    )
    return jobs
