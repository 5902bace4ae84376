"""Run a sweep: every rollout of a spec, in parallel, resumable, into one table.

Output folder (``<out>``)::

    manifest.json        the spec and its expansion: per row its index, key, variant,
                         varying parameters and draw indices (written before any rollout)
    rows/<key>.json      one file per finished rollout: metrics, divergence, wall time, the
                         resolved config. Written atomically (temporary file, fsync,
                         os.replace): a file under this name is always complete, and it is
                         the only thing that marks a rollout finished.
    logs/<key>.mcap      per-rollout MCAP logs (spec ``logs = true``)
    results.csv          consolidated: one row per rollout of the spec, in expansion order
    results.parquet      the same, when pyarrow is installed
    status.json          rows finished / total, and whether the sweep is complete

The key of a rollout is the sha256 of the package version and its resolved config's fields that
differ from their defaults (:func:`umsnn_mj.studies.spec.config_key`),
so a rerun of the same spec skips every finished key, whatever killed the earlier run.

The folder is the sweep's own: a sweep writes only into a folder it created (or an empty
one) or one whose manifest is of the same spec; a user's folder, a file, or another spec's
sweep is refused with one line (:func:`claim_folder`). results.csv and status.json are
never removed: each is replaced whole (written beside, then renamed) when the new one is
complete, so a rerun stopped in any way (a signal, ``kill -9``, a full disk) leaves the
previous table. A stop (SIGINT, SIGTERM, SIGHUP) kills the pool's workers, writes the
table of the rows finished and exits 130 / 143 / 129; the workers also die with the
sweep if it is killed (Linux: PR_SET_PDEATHSIG), so the lock is free for the resume.

Identical configs reached twice in one spec (e.g. two variants that resolve to the same
config) run once and fill both rows.

Backends: ``local`` is a :class:`concurrent.futures.ProcessPoolExecutor` with the
``spawn`` start method (one rollout per task, ``workers`` processes, default all
cores); ``ray`` submits one Ray task per rollout to ``ray.init(address=...)`` (or to the
Ray already initialised in this process). Results come back to this process, which
alone writes ``<out>``, so a Ray cluster needs no shared file system; the nodes need the
package installed (``pip install 'umsnn-mj[ray]'``).
"""

from __future__ import annotations

import contextlib
import itertools
import json
import math
import os
import shutil
import sys
import time
from collections.abc import Callable, Iterable
from pathlib import Path

from umsnn_mj.errors import ConfigError, UmsnnError
from umsnn_mj.studies.spec import Job, Spec, expand, load_spec

WALL_COLUMNS = ("wall_time_s",)  # differ between runs of the same spec; all others do not
# results.csv's own columns: a varying key of the same name (a variant's ``seed``) is one of them
FIXED_COLUMNS = ("index", "variant", "random_draw", "mc_draw", "seed", "key", "diverged", "reason", *WALL_COLUMNS)
ROW_VERSION = 1


class SweepError(UmsnnError):
    """A sweep could not finish: rollouts raised, a backend is missing, the folder is in use."""

    exit_code = 1


# --- one rollout (runs in a worker process or a Ray task) ------------------------------------


def run_rollout(cfg, key: str, *, log_path: str | None = None, return_log: bool = False) -> dict:
    """Simulate ``cfg`` and return its result row (and, with ``return_log``, the MCAP bytes)."""
    from umsnn_mj.sim.run import rollout_metrics, simulate_logged, versions
    from umsnn_mj.sim.runner import build_model, simulate

    t0 = time.perf_counter()
    model, xml = build_model(cfg, return_xml=True)
    t1 = time.perf_counter()
    log_bytes = None
    if log_path is not None or return_log:
        import tempfile

        tmpdir = tempfile.mkdtemp(prefix="umsnn-sweep-") if return_log else None
        path = os.path.join(tmpdir, f"{key}.mcap") if return_log else log_path
        try:
            r = simulate_logged(cfg, path, model=model, xml=xml)
            t2 = time.perf_counter()
            if return_log:
                with open(path, "rb") as f:
                    log_bytes = f.read()
        finally:
            if tmpdir is not None:
                shutil.rmtree(tmpdir, ignore_errors=True)
    else:
        r = simulate(cfg, model=model)
        t2 = time.perf_counter()
    metrics = dict(rollout_metrics(r))
    t3 = time.perf_counter()
    for k, v in metrics.items():  # JSON has no NaN/Inf
        if isinstance(v, float) and not math.isfinite(v):
            metrics[k] = None
    row = {
        "row_version": ROW_VERSION,
        "key": key,
        "diverged": bool(r.diverged),
        "reason": r.reason,
        "n_steps": int(r.n_steps),
        "env_steps": int(r.n_steps * cfg.sim.control_every),
        "metrics": metrics,
        "wall_time_s": t3 - t0,
        "timing": {"build_s": t1 - t0, "simulate_s": t2 - t1, "finish_s": t3 - t2},
        "versions": versions(),
        "config": cfg.to_dict(),
    }
    if return_log:
        row["_log"] = log_bytes
    return row


def _start_method() -> str:
    """``fork`` where it is safe: on Linux, from a process with no other thread (a forked
    worker starts in milliseconds with this process's imports and compiled loop); else
    ``spawn`` (each worker imports and loads the compiled loop itself, ~0.5-1 s)."""
    import multiprocessing as mp
    import sys
    import threading

    if sys.platform.startswith("linux") and threading.active_count() == 1 and "fork" in mp.get_all_start_methods():
        return "fork"
    return "spawn"


def _worker_init(cfg=None, parent: int | None = None) -> None:
    """Pool workers leave SIGINT, SIGTERM and SIGHUP to the parent, which kills them; they die
    with the parent (Linux: PR_SET_PDEATHSIG), so a ``kill -9`` of the sweep leaves no worker
    holding its folder. A 2-step rollout of ``cfg`` loads the compiled closed loop (numba), so
    that cost is paid at pool start and not by the first rollout's wall time."""
    import signal

    for name in ("SIGINT", "SIGTERM", "SIGHUP"):
        if hasattr(signal, name):
            signal.signal(getattr(signal, name), signal.SIG_IGN)
    _die_with_parent(parent)
    if cfg is not None:
        _warm_up(cfg)


def _die_with_parent(parent: int | None) -> None:
    """Ask the kernel for SIGKILL when the parent dies (Linux prctl); if the parent is already
    gone (it died before this call), exit now."""
    if not sys.platform.startswith("linux"):
        return
    try:
        import ctypes
        import signal

        libc = ctypes.CDLL(None, use_errno=True)
        libc.prctl(1, int(signal.SIGKILL), 0, 0, 0)  # PR_SET_PDEATHSIG = 1
    except (OSError, AttributeError):  # pragma: no cover - no libc prctl
        return
    if parent is not None and os.getppid() != parent:
        os._exit(1)


def _warm_up(cfg) -> int:
    from umsnn_mj.sim.config import apply_overrides
    from umsnn_mj.sim.presets import get_preset
    from umsnn_mj.sim.runner import simulate

    if isinstance(cfg, str):
        cfg = get_preset(cfg)
    simulate(apply_overrides(cfg, {"sim.duration": 2 * cfg.sim.control_period}))
    return os.getpid()


# --- the results folder ----------------------------------------------------------------------


def _write_atomic(path: Path, data: bytes) -> None:
    """Write ``path`` whole or not at all: a temporary file beside it, fsync, os.replace (the
    temporary file is removed if anything fails, a full disk included)."""
    tmp = path.with_name(f"{path.name}.{os.getpid()}.tmp")
    try:
        with open(tmp, "wb") as f:
            f.write(data)
            f.flush()
            os.fsync(f.fileno())
        os.replace(tmp, path)
    except BaseException:
        with contextlib.suppress(OSError):
            tmp.unlink()
        raise


def _write_json(path: Path, obj) -> None:
    text = json.dumps(obj, indent=1, sort_keys=True, allow_nan=False, default=str)
    _write_atomic(path, (text + "\n").encode())


def read_row(out: Path, key: str) -> dict | None:
    """The finished row of ``key``, or None (missing, unreadable or not this key's)."""
    try:
        row = json.loads((Path(out) / "rows" / f"{key}.json").read_text())
    except (OSError, ValueError):
        return None
    if not isinstance(row, dict) or row.get("key") != key or "metrics" not in row:
        return None
    return row


def _is_finished(out: Path, key: str, logs: bool) -> bool:
    if read_row(out, key) is None:
        return False
    return not logs or (out / "logs" / f"{key}.mcap").is_file()


def _clean_tmp(out: Path) -> None:
    """Remove temporary files left by killed runs (the folder lock says no one else writes)."""
    for d in (out / "rows", out / "logs"):
        if d.is_dir():
            for p in d.iterdir():
                if p.name.endswith((".tmp", ".partial")):
                    p.unlink(missing_ok=True)


def _pid_alive(pid: int) -> bool:
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except PermissionError:
        return True
    return True


class _Lock:
    """An exclusive lock on ``<out>/.lock`` (released by the OS when the process dies), which
    holds the owner's pid. A lock still held while its owner is gone (held by orphans of a
    killed sweep, e.g. pool workers of an older version) is taken over with a notice: the
    lock file is replaced by a new one, which this process locks."""

    def __init__(self, out: Path):
        self.path = out / ".lock"
        self.f = None

    def _try(self) -> int:
        """0 if locked; else the owner's pid (-1 if the file does not say)."""
        import fcntl

        self.f = open(self.path, "a+")  # noqa: SIM115 - held until __exit__
        try:
            fcntl.flock(self.f, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except OSError:
            self.f.seek(0)
            owner = self.f.read().strip()
            self.f.close()
            self.f = None
            return int(owner) if owner.isdigit() else -1
        self.f.seek(0)
        self.f.truncate()
        self.f.write(f"{os.getpid()}\n")
        self.f.flush()
        return 0

    def __enter__(self):
        try:
            import fcntl  # noqa: F401
        except ImportError:  # pragma: no cover - not POSIX
            self.f = open(self.path, "a")
            return self
        owner = self._try()
        if owner > 0 and not _pid_alive(owner):
            print(f"sweep: {self.path} was held for process {owner}, which is gone; taking it over", file=sys.stderr)
            self.path.unlink(missing_ok=True)
            owner = self._try()
        if owner:
            who = f" (process {owner})" if owner > 0 else ""
            raise SweepError(f"another sweep{who} is writing {self.path.parent}; wait for it or choose another --out")
        return self

    def __exit__(self, *exc):
        if self.f is not None:
            self.f.close()


def _manifest(spec: Spec, jobs: list[Job], study: str | None = None) -> dict:
    return {
        "name": spec.name,
        "plant": spec.plant,
        "source": spec.source,
        "spec": spec.raw,
        "spec_id": spec_id(spec),
        "study": study,
        "metrics": list(spec.metrics),
        "objective": spec.objective,
        "logs": spec.logs,
        "varying": spec.varying,
        "grid": list(spec.grid),
        "random": list(spec.random.dists) if spec.random else [],
        "monte_carlo": list(spec.monte_carlo.dists) if spec.monte_carlo else [],
        "variants": [v.name for v in spec.variants],
        "jobs": [
            {
                "index": j.index,
                "key": j.key,
                "variant": j.variant,
                "params": j.params,
                "random_draw": j.random_draw,
                "mc_draw": j.mc_draw,
                "seed": j.config.seed,
            }
            for j in jobs
        ],
    }


MANIFEST_KEYS = ("name", "metrics", "varying", "random", "monte_carlo", "jobs")


def read_manifest(out: str | Path) -> dict:
    p = Path(out) / "manifest.json"
    try:
        man = json.loads(p.read_text())
    except (OSError, ValueError):
        raise ConfigError(f"{p}: missing or unreadable; is {out} a sweep folder?") from None
    missing = [k for k in MANIFEST_KEYS if not isinstance(man, dict) or k not in man]
    if missing:
        raise ConfigError(f"{p}: not a sweep manifest (no {', '.join(missing)}); is {out} a sweep folder?")
    bad = [
        j for j in man["jobs"] if not isinstance(j, dict) or not {"index", "key", "variant", "params", "seed"} <= set(j)
    ]
    if not isinstance(man["jobs"], list) or bad:
        raise ConfigError(
            f"{p}: its jobs are not a list of rows with index, key, variant, params and seed; is it a sweep manifest?"
        )
    return man


def spec_id(spec: Spec) -> str:
    """What makes two specs the same study: the sha256 of the spec as parsed (its TOML
    values, with the command line's changes applied), without its ``out``."""
    import hashlib

    raw = {k: v for k, v in spec.raw.items() if k != "out"}
    text = json.dumps(raw, sort_keys=True, default=str, separators=(",", ":"))
    return hashlib.sha256(text.encode()).hexdigest()


OWN_ENTRIES = {".lock", "rows", "logs"}  # a folder holding only these (empty) is a fresh sweep's


def claim_folder(out: Path, spec: Spec, *, study: str | None = None) -> None:
    """Make ``out`` this sweep's folder, or refuse with one line (ConfigError).

    Accepted: a folder that does not exist (created here), an empty one, one left by a sweep
    killed before its manifest (only .lock, rows/, logs/, empty), and one whose manifest is
    this study's: the same spec (:func:`spec_id`), or with ``study`` given (a study that
    extends its own plan, e.g. robustness with more seeds), a manifest of the same
    ``study``. Anything else (a file, a user's folder, another spec's sweep) is refused."""
    from umsnn_mj.errors import check_output_dir, os_error_text

    check_output_dir(out, what="sweep folder")
    if out.exists():
        entries = {p.name: p for p in out.iterdir()}
        man = out / "manifest.json"
        if man.is_file():
            try:
                old = json.loads(man.read_text())
            except (OSError, ValueError):
                old = None
            if not isinstance(old, dict) or "jobs" not in old:
                raise ConfigError(f"{out} holds a manifest.json that is not a sweep's: choose another --out")
            # a manifest of an older version has no "study": its name was the study's
            same = (
                (old.get("study", old.get("name")) == study)
                if study is not None
                else (
                    old.get("spec_id") == spec_id(spec)
                    if "spec_id" in old
                    else {k: v for k, v in (old.get("spec") or {}).items() if k != "out"}
                    == {k: v for k, v in spec.raw.items() if k != "out"}
                )
            )
            if not same:
                raise ConfigError(
                    f"{out} holds the sweep of another spec ({old.get('name')!r}, "
                    f"{len(old['jobs'])} rows): choose another --out, or rerun that "
                    "spec to resume it"
                )
        elif entries:
            own = set(entries) <= OWN_ENTRIES and all(not p.is_dir() or not any(p.iterdir()) for p in entries.values())
            if not own:
                raise ConfigError(
                    f"{out} is not empty and is not a sweep folder (no "
                    "manifest.json): choose another --out (a new or empty folder)"
                )
    try:
        (out / "rows").mkdir(parents=True, exist_ok=True)
        if spec.logs:
            (out / "logs").mkdir(exist_ok=True)
    except OSError as exc:
        raise ConfigError(f"cannot create the sweep folder {out}: {os_error_text(exc)}; choose another --out") from None


def _cell(v):
    if isinstance(v, (list, tuple, dict)):
        return json.dumps(v)
    return v


def result_rows(out: str | Path, manifest: dict | None = None) -> list[dict]:
    """The finished rows of a sweep as flat dicts (results.csv's columns), in expansion order."""
    out = Path(out)
    man = manifest or read_manifest(out)
    cache: dict[str, dict | None] = {}
    rows = []
    for j in man["jobs"]:
        key = j["key"]
        if key not in cache:
            cache[key] = read_row(out, key)
        r = cache[key]
        if r is None:
            continue
        row = {"index": j["index"], "variant": j["variant"]}
        row.update({k: v for k, v in j["params"].items() if k not in FIXED_COLUMNS})
        if man["random"]:
            row["random_draw"] = j["random_draw"]
        if man["monte_carlo"]:
            row["mc_draw"] = j["mc_draw"]
        row.update({"seed": j["seed"], "key": key, "diverged": r["diverged"], "reason": r["reason"]})
        for m in man["metrics"]:
            row[m] = r["metrics"].get(m)
        row["wall_time_s"] = r["wall_time_s"]
        rows.append(row)
    return rows


def consolidate(out: str | Path, *, parquet: bool = True) -> dict:
    """Write results.csv (+ results.parquet) and status.json from the finished rows. Without
    ``parquet`` (a sweep stopping on a signal, which must exit at once), a results.parquet
    that no longer matches the table is removed; the next consolidation writes it again."""
    import csv
    import io

    out = Path(out)
    man = read_manifest(out)
    rows = result_rows(out, man)
    cols = ["index", "variant", *(k for k in man["varying"] if k not in FIXED_COLUMNS)]
    if man["random"]:
        cols.append("random_draw")
    if man["monte_carlo"]:
        cols.append("mc_draw")
    cols += ["seed", "key", "diverged", "reason", *(m for m in man["metrics"] if m not in FIXED_COLUMNS), *WALL_COLUMNS]
    buf = io.StringIO()
    w = csv.DictWriter(buf, fieldnames=cols, lineterminator="\n")
    w.writeheader()
    for r in rows:
        w.writerow({k: _cell(r.get(k)) for k in cols})
    _write_atomic(out / "results.csv", buf.getvalue().encode())
    (out / "results.parquet").unlink(missing_ok=True)  # it no longer matches the table
    keys = {j["key"] for j in man["jobs"]}
    done = {r["key"] for r in rows}
    status = {
        "rows_total": len(man["jobs"]),
        "rows_finished": len(rows),
        "rollouts_total": len(keys),
        "rollouts_finished": len(done),
        "diverged": sum(bool(r["diverged"]) for r in rows),
        "complete": len(rows) == len(man["jobs"]),
    }
    _write_json(out / "status.json", status)  # before the parquet copy: a stop while it is
    if parquet:  # written (a signal at the sweep's very end) still leaves table and status
        _write_parquet(out, cols, rows)
    return status


def _write_parquet(out: Path, cols: list[str], rows: list[dict]) -> None:
    """results.parquet (when pyarrow is installed), replaced whole like results.csv."""
    try:
        import pyarrow as pa
        import pyarrow.parquet as pq
    except ImportError:
        return
    data = {}
    for c in cols:
        vals = [_cell(r.get(c)) for r in rows]
        if any(isinstance(v, float) for v in vals) and all(
            v is None or (isinstance(v, (int, float)) and not isinstance(v, bool)) for v in vals
        ):
            vals = [None if v is None else float(v) for v in vals]
        data[c] = vals
    tmp = out / f"results.parquet.{os.getpid()}.tmp"
    try:
        pq.write_table(pa.table(data), tmp)
        os.replace(tmp, out / "results.parquet")
    except BaseException:
        tmp.unlink(missing_ok=True)
        raise


# --- backends --------------------------------------------------------------------------------


def _local(
    jobs: list[Job],
    *,
    out: Path,
    logs: bool,
    workers: int,
    on_result: Callable[[Job, dict], None],
    on_error: Callable[[Job, BaseException], None],
):
    import multiprocessing as mp
    from concurrent.futures import FIRST_COMPLETED, ProcessPoolExecutor, wait

    method = _start_method()
    if method == "fork":  # the workers inherit the imports and the loaded compiled loop
        _warm_up(jobs[0].config)
    ex = ProcessPoolExecutor(
        max_workers=workers,
        mp_context=mp.get_context(method),
        initializer=_worker_init,
        initargs=(None if method == "fork" else jobs[0].config, os.getpid()),
    )
    pending: dict = {}
    todo = iter(jobs)

    def submit(n: int) -> None:
        for job in itertools.islice(todo, max(n, 0)):
            lp = str(out / "logs" / f"{job.key}.mcap") if logs else None
            pending[ex.submit(run_rollout, job.config, job.key, log_path=lp)] = job

    try:
        submit(2 * workers)
        while pending:
            done, _ = wait(pending, return_when=FIRST_COMPLETED)
            for f in done:
                job = pending.pop(f)
                exc = f.exception()
                if exc is None:
                    on_result(job, f.result())
                else:
                    on_error(job, exc)
            submit(2 * workers - len(pending))
    except BaseException:
        procs = list((getattr(ex, "_processes", None) or {}).values())
        for p in procs:
            p.kill()  # do not wait for the running rollouts (workers ignore SIGTERM)
        ex.shutdown(wait=False, cancel_futures=True)
        for p in procs:
            p.join(timeout=1.0)  # reaped: no zombie, no worker left holding the folder
        raise
    ex.shutdown(wait=True)


def _ray(
    jobs: list[Job],
    *,
    address: str | None,
    logs: bool,
    workers: int | None,
    on_result: Callable[[Job, dict], None],
    on_error: Callable[[Job, BaseException], None],
):
    try:
        import ray
    except ImportError:
        raise SweepError("backend ray needs Ray: pip install 'umsnn-mj[ray]'") from None
    started = False
    if not ray.is_initialized():
        kw = {"address": address, "log_to_driver": False}
        if address is None:
            kw.update(num_cpus=workers, include_dashboard=False)
        try:
            ray.init(**kw)
        except ConnectionError as exc:
            raise SweepError(f"cannot reach the Ray cluster at {address}: {exc}") from None
        started = True
    try:
        task = ray.remote(num_cpus=1, max_retries=3)(run_rollout)
        cpus = int(ray.cluster_resources().get("CPU", 1))
        window = 2 * (workers or cpus)
        pending: dict = {}
        todo = iter(jobs)

        def submit(n: int) -> None:
            for job in itertools.islice(todo, max(n, 0)):
                pending[task.remote(job.config, job.key, return_log=logs)] = job

        try:
            submit(window)
            while pending:
                ready, _ = ray.wait(list(pending), num_returns=1)
                for ref in ready:
                    job = pending.pop(ref)
                    try:
                        row = ray.get(ref)
                    except Exception as exc:  # the task raised, or its node was lost
                        on_error(job, exc)
                    else:
                        on_result(job, row)
                submit(window - len(pending))
        except BaseException:
            for ref in pending:
                ray.cancel(ref, force=True)
            raise
    finally:
        if started:
            ray.shutdown()


# --- the sweep -------------------------------------------------------------------------------


def _unique(jobs: Iterable[Job]) -> list[Job]:
    seen, out = set(), []
    for j in jobs:
        if j.key not in seen:
            seen.add(j.key)
            out.append(j)
    return out


def run_sweep(
    spec: Spec | str | Path,
    *,
    backend: str = "local",
    address: str | None = None,
    workers: int | None = None,
    progress: bool = True,
    out: str | Path | None = None,
    stats: dict | None = None,
    study: str | None = None,
) -> Path:
    """Run every unfinished rollout of ``spec``; returns the path of results.csv.

    ``spec``: a :class:`Spec` or the path of a TOML spec. ``backend``: "local" (process pool
    of ``workers`` processes, default os.cpu_count()) or "ray" (``address`` of a cluster, or
    None for a local Ray with ``workers`` CPUs, or the Ray this process already initialised).
    ``out`` overrides the spec's folder. ``stats``, if given, receives counts and timings.
    ``study``: the name of a study that may extend its own plan in the same folder (see
    :func:`claim_folder`); without it, only the same spec resumes a folder.

    The previous results.csv and status.json stay until the new ones replace them (written
    beside, then renamed), whatever stops this run. A full disk ends the sweep with one line
    (SweepError) and leaves no temporary file; rerun to resume.
    """
    if not isinstance(spec, Spec):
        spec = load_spec(spec)
    if backend not in ("local", "ray"):
        raise ConfigError(f"backend {backend!r}: allowed local, ray")
    if workers is not None and (not isinstance(workers, int) or workers < 1):
        raise ConfigError(f"workers = {workers!r}: an integer >= 1")
    t_start = time.perf_counter()
    jobs = expand(spec)  # every config built and checked before anything runs or is written
    out = Path(out) if out is not None else spec.out
    claim_folder(out, spec, study=study)
    try:
        return _run_in(
            out,
            spec,
            jobs,
            backend=backend,
            address=address,
            workers=workers,
            progress=progress,
            stats=stats,
            study=study,
            t_start=t_start,
        )
    except OSError as exc:
        from umsnn_mj.errors import os_error_text

        if exc.errno is None:
            raise
        done = (stats or {}).get("rows_finished")
        kept = f"; {done} rows kept" if done is not None else ""
        raise SweepError(
            f"sweep {spec.name} stopped: {exc.filename or out}: {os_error_text(exc)}"
            f"{kept}; free space (or fix the folder) and rerun the same command to "
            "resume"
        ) from None


def _run_in(
    out: Path, spec: Spec, jobs: list[Job], *, backend, address, workers, progress, stats, study, t_start
) -> Path:
    with _Lock(out):
        _clean_tmp(out)
        for p in out.glob("*.tmp"):  # results/status/manifest temporaries of a killed run
            p.unlink(missing_ok=True)
        manifest = _manifest(spec, jobs, study)
        try:
            same = json.loads((out / "manifest.json").read_text()) == json.loads(
                json.dumps(manifest, sort_keys=True, allow_nan=False, default=str)
            )
        except (OSError, ValueError):
            same = False
        if not same:
            _write_json(out / "manifest.json", manifest)
        counters = {"done": 0, "diverged": 0, "env_steps": 0, "sim_s": 0.0, "write_s": 0.0, "worker_s": 0.0}
        bar = None
        try:  # from here on, whatever stops the sweep, the table of the rows finished is written
            unique = _unique(jobs)
            todo = [j for j in unique if not _is_finished(out, j.key, spec.logs)]
            n_skip = len(unique) - len(todo)
            n_workers = workers or os.cpu_count() or 1
            if backend == "local":
                n_workers = max(1, min(n_workers, len(todo)))
            errors: list[tuple[Job, BaseException]] = []
            if progress and todo:
                from tqdm import tqdm

                from umsnn_mj.progress import bar as progress_bar

                tqdm.monitor_interval = 0  # no monitor thread: the pool may then fork (_start_method)
                bar = progress_bar(
                    total=len(unique),
                    initial=n_skip,
                    unit="rollout",
                    dynamic_ncols=True,
                    desc=spec.name,
                    smoothing=0.05,
                    file=sys.stderr,
                )
            t_run = time.perf_counter()

            def on_result(job: Job, row: dict) -> None:
                t0 = time.perf_counter()
                log = row.pop("_log", None)
                if log is not None:
                    _write_atomic(out / "logs" / f"{job.key}.mcap", log)
                _write_json(out / "rows" / f"{job.key}.json", row)
                counters["write_s"] += time.perf_counter() - t0
                counters["done"] += 1
                counters["diverged"] += bool(row["diverged"])
                counters["env_steps"] += row["env_steps"]
                counters["sim_s"] += row["timing"]["simulate_s"]
                counters["worker_s"] += row["wall_time_s"]
                if bar is not None:
                    el = time.perf_counter() - t_run
                    bar.set_postfix(
                        diverged=counters["diverged"],
                        steps_s=f"{counters['env_steps'] / max(el, 1e-9):.3g}",
                        refresh=False,
                    )
                    bar.update(1)

            def on_error(job: Job, exc: BaseException) -> None:
                errors.append((job, exc))
                if bar is not None:
                    bar.update(1)

            if todo:
                if backend == "local":
                    _local(todo, out=out, logs=spec.logs, workers=n_workers, on_result=on_result, on_error=on_error)
                else:
                    _ray(todo, address=address, logs=spec.logs, workers=workers, on_result=on_result, on_error=on_error)
        except BaseException:
            _finish(out, bar, stats, counters, quiet=True)
            raise
        t_end = time.perf_counter()
        status = _finish(out, bar, stats, counters)
        if stats is not None:
            stats.update(
                counters,
                skipped=n_skip,
                ran=len(todo),
                workers=n_workers,
                backend=backend,
                total_s=t_end - t_start,
                run_s=t_end - t_run,
                errors=len(errors),
                **status,
            )
    if errors:
        job, exc = errors[0]
        raise SweepError(
            f"{len(errors)} of {len(todo)} rollouts raised (first: rollout "
            f"{job.index}, variant {job.variant}, {job.params}: "
            f"{type(exc).__name__}: {exc})".replace("\n", " ")
        )
    return out / "results.csv"


def _finish(out: Path, bar, stats, counters, *, quiet: bool = False) -> dict:
    """Close the bar and consolidate. After another exception (``quiet``), a consolidation
    that fails too (a full disk) leaves the previous table in place and says nothing more."""
    if bar is not None:
        bar.close()
    try:
        status = consolidate(out, parquet=not quiet)
    except (OSError, KeyboardInterrupt):
        if not quiet:
            raise
        return {}
    if stats is not None:
        stats.update(status)
    return status


# --- the CLI's functions ---------------------------------------------------------------------


def sweep_cli(
    spec_path,
    *,
    backend: str = "local",
    address: str | None = None,
    workers: int | None = None,
    plot: bool = False,
    out: str | None = None,
    progress: bool = True,
    duration: float | None = None,
) -> int:
    """``umsnn-mj sweep SPEC``: run it, print where the results are (and summarise with --plot)."""
    changes = {"duration": duration} if duration is not None else None
    spec = load_spec(spec_path, changes=changes)
    stats: dict = {}
    try:
        path = run_sweep(
            spec, backend=backend, address=address, workers=workers, progress=progress, out=out, stats=stats
        )
    except KeyboardInterrupt as exc:
        from umsnn_mj.errors import signame_of

        print(
            f"sweep {spec.name}: stopped by {signame_of(exc)} with "
            f"{stats.get('rows_finished', '?')} of {stats.get('rows_total', '?')} rows finished; "
            "rerun the same command to resume",
            file=sys.stderr,
        )
        raise
    print(
        f"sweep {spec.name}: {stats['rows_finished']} rows ({stats['ran']} run, "
        f"{stats['skipped']} already finished, {stats['diverged']} diverged) in "
        f"{stats['total_s']:.1f} s -> {path}"
    )
    if plot:
        from umsnn_mj.studies.summary import summarize

        for p in summarize(path.parent):
            print(f"  {p}")
    return 0


def summarize_cli(out) -> int:
    """``umsnn-mj summarize OUT``: plots and summary.md of a sweep folder."""
    read_manifest(out)  # not a sweep folder: one line, before the plotting imports
    from umsnn_mj.studies.summary import summarize

    for p in summarize(out):
        print(f"  {p}")
    return 0


# --- speed -----------------------------------------------------------------------------------


def _pool_start(workers: int, plant: str) -> float:
    """Seconds for a pool of ``workers`` to be ready: spawn, imports, JIT load (_worker_init)."""
    import multiprocessing as mp
    from concurrent.futures import ProcessPoolExecutor

    t0 = time.perf_counter()
    with ProcessPoolExecutor(max_workers=workers, mp_context=mp.get_context(_start_method())) as ex:
        list(ex.map(_warm_up, [plant] * workers))
    return time.perf_counter() - t0


def bench_sweep(
    n_rollouts: int | None = None,
    duration: float = 20.0,
    *,
    plant: str = "manipulator",
    workers: int | None = None,
    verbose: bool = True,
) -> dict:
    """Env-steps per second of a sweep on all local cores vs one core, and the overhead.

    Runs ``n_rollouts`` (default 4 per core) distinct rollouts of ``duration`` s of the
    plant's default preset twice, with 1 worker and with ``workers`` (default all cores),
    each into a fresh temporary folder, timed from run_sweep's call to its return (pool
    start, row writes and consolidation included). Reported: env-steps/s and their ratio,
    with and without the pool start (timed on its own: spawn, imports, JIT load); the
    per-rollout overhead = model build + metrics (in the worker, outside simulate()) + the
    parent's row write (with fsync); and the idle worker time per rollout (pool start,
    IPC, workers without work at the end).
    """
    import tempfile

    from umsnn_mj.studies.spec import parse_spec

    nw = workers or os.cpu_count() or 1
    n = n_rollouts or 4 * nw
    raw = {
        "name": "bench",
        "plant": plant,
        "duration": duration,
        "grid": {"controller.K1": [2.0 + 1e-6 * i for i in range(n)]},
    }
    spec = parse_spec(raw, source="bench")
    _warm_up(plant)  # this process first: both timings then start from the same warm parent
    res = {}
    for w in sorted({1, nw}):
        start = _pool_start(w, plant)
        with tempfile.TemporaryDirectory() as tmp:
            st: dict = {}
            t0 = time.perf_counter()
            run_sweep(spec, workers=w, progress=False, out=tmp, stats=st)
            wall = time.perf_counter() - t0
        res[w] = {
            "workers": w,
            "wall_s": wall,
            "pool_start_s": start,
            "env_steps": st["env_steps"],
            "steps_per_s": st["env_steps"] / wall,
            "steps_per_s_steady": st["env_steps"] / max(wall - start, 1e-9),
            "sim_s_per_rollout": st["sim_s"] / n,
            "overhead_s_per_rollout": (st["worker_s"] - st["sim_s"] + st["write_s"]) / n,
            "idle_s_per_rollout": (w * wall - st["worker_s"]) / n,
            "write_s_per_rollout": st["write_s"] / n,
        }
    one, all_ = res[1], res[nw]
    out = {
        "plant": plant,
        "n_rollouts": n,
        "duration": duration,
        "workers": nw,
        "one_core": one,
        "all_cores": all_,
        "speedup": all_["steps_per_s"] / one["steps_per_s"],
        "speedup_steady": all_["steps_per_s_steady"] / one["steps_per_s_steady"],
    }
    out["overhead_pct_of_rollout"] = 100 * all_["overhead_s_per_rollout"] / all_["sim_s_per_rollout"]
    if verbose:
        print(
            f"sweep bench: {n} x {duration:g} s {plant} rollouts ({one['sim_s_per_rollout']:.2f} s each in simulate())"
        )
        for r in (one, all_):
            print(
                f"  {r['workers']:>2} worker(s): {r['wall_s']:6.2f} s wall, "
                f"{r['steps_per_s']:9.0f} env-steps/s ({r['steps_per_s_steady']:.0f} without the "
                f"{r['pool_start_s']:.2f} s pool start), overhead "
                f"{r['overhead_s_per_rollout'] * 1e3:.1f} ms/rollout (row write "
                f"{r['write_s_per_rollout'] * 1e3:.2f} ms), idle {r['idle_s_per_rollout'] * 1e3:.0f} "
                "ms/rollout"
            )
        print(
            f"  speed-up {nw} cores / 1 core: {out['speedup']:.2f}x, {out['speedup_steady']:.2f}x "
            f"without pool start (target >= 1.8x on 2 cores); per-rollout overhead "
            f"{out['overhead_pct_of_rollout']:.1f} % of a rollout (target < 5 % of a 60 s one)"
        )
    return out
