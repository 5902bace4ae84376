"""The ``umsnn-mj`` command line: argument parsing only; each command calls one function.

Errors a user can fix (:class:`umsnn_mj.errors.UmsnnError`) become one line on
stderr and a non-zero exit code (the error's ``exit_code``).
"""

from __future__ import annotations

import argparse
import sys

from umsnn_mj.errors import UmsnnError

DESCRIPTION = """\
The adaptive neural-network tracking controller of "Adaptive neural network tracking control
for underactuated systems with matched and mismatched disturbances" (Nonlinear Dyn., 2019), in
MuJoCo, on its two plants: a two-link arm with a passive elbow (manipulator) and a
pendulum-driven cart (vibro-cart)."""

EPILOG = """\
examples:
  umsnn-mj run manipulator                      the paper's arm scenario, default preset
  umsnn-mj run manipulator --law my_law.py:MyLaw  your own law on the same loop, log, metrics
  umsnn-mj run vibro-cart --duration 66 --video ten motion cycles, and a video of them
  umsnn-mj config manipulator                   every --set key: value, default, allowed, unit
  umsnn-mj run manipulator --live --realtime    watch it in Foxglove while it runs
  umsnn-mj report                               the paper's claims beside what we measure

exit codes: 0 ok, 1 a check failed or a run stopped on an error, 2 bad input,
3 a run diverged, 129/130/143 a run stopped by SIGHUP/SIGINT/SIGTERM (its data kept)."""

PLANT_NAMES = ("manipulator", "vibro-cart")


class _Parser(argparse.ArgumentParser):
    """argparse that prints a one-line error (usage stays available with --help)."""

    def error(self, message: str) -> None:  # pragma: no cover - exercised through main()
        self.exit(2, f"{self.prog}: error: {message}\n")


def _plant_arg(p: argparse.ArgumentParser) -> None:
    p.add_argument("plant", choices=PLANT_NAMES, metavar="{" + ",".join(PLANT_NAMES) + "}")


def _law_arg(p: argparse.ArgumentParser) -> None:
    p.add_argument(
        "--law",
        default=None,
        metavar="LAW",
        help="adaptive-nn (the paper's, default), pd, computed-torque, an installed "
        "entry point (umsnn-mj laws), path/to/file.py:Class or package.module:Class; "
        "its parameters: --set law.<name>=value (umsnn-mj config PLANT --law LAW)",
    )


def _window_args(p: argparse.ArgumentParser) -> None:
    p.add_argument("--start", type=float, default=None, help="s, from this simulated time (inclusive)")
    p.add_argument("--end", type=float, default=None, help="s, up to this simulated time (inclusive)")


def build_parser() -> argparse.ArgumentParser:
    parser = _Parser(
        prog="umsnn-mj", description=DESCRIPTION, epilog=EPILOG, formatter_class=argparse.RawDescriptionHelpFormatter
    )
    parser.add_argument("--version", action="store_true", help="print the version and exit")
    sub = parser.add_subparsers(dest="command", parser_class=_Parser)

    p = sub.add_parser("crosscheck", help="check that MuJoCo and the paper's equations agree")
    # no `choices` here: argparse checks an empty nargs="*" list against them; get_plant()
    # rejects unknown names with a one-line error naming the allowed plants
    p.add_argument("plant", nargs="*", metavar="{" + ",".join(PLANT_NAMES) + "}")
    p.add_argument("--json", metavar="PATH", help="also write the figures as JSON to PATH")
    p.add_argument("--states", type=int, default=200, help="random states per comparison (>= 100)")
    p.add_argument("--seed", type=int, default=0)
    p = sub.add_parser("run", help="run the adaptive NN controller (or any law) in closed loop, log every step")
    _plant_arg(p)
    p.add_argument(
        "--preset",
        default="default",
        help="default, paper-literal (arm also: theorem1; cart also: pd, computed-torque)",
    )
    _law_arg(p)
    p.add_argument(
        "--set",
        dest="overrides",
        action="append",
        default=[],
        metavar="KEY=VALUE",
        help="override a config field, e.g. controller.K1=3, params.a2=0, sim.timestep=1e-4",
    )
    p.add_argument("--duration", type=float, help="simulated seconds (sim.duration)")
    p.add_argument(
        "--log-rate",
        metavar="HZ",
        help="samples per second in the log (log.rate_hz; default 1000; 'full' = every "
        "control step); metrics always use every step",
    )
    p.add_argument("--seed", type=int, help="seed (recorded; used by randomised studies)")
    p.add_argument(
        "--out",
        help="run directory (default runs/<timestamp>-<plant>-<preset>; "
        "'.partial' while running, '.incomplete' if stopped early)",
    )
    p.add_argument(
        "--mjcf",
        help="run on your own MJCF of the plant, simulated as written (the same "
        "joint and actuator names); params then set the law's nominal model only",
    )
    p.add_argument(
        "--mjcf-params",
        action="store_true",
        help="with --mjcf: apply params (and model_error_pct) to your MJCF too; a warning "
        "names every value they replace",
    )
    p.add_argument("--no-progress", action="store_true", help="no progress bar")
    p.add_argument("--video", action="store_true", help="also render video.mp4 from the log")
    p.add_argument(
        "--no-scene",
        action="store_true",
        help="leave the Foxglove 3D scene (/tf, /scene) out of the log (log.scene=false)",
    )
    p.add_argument(
        "--live", action="store_true", help="serve the run to Foxglove over a WebSocket on localhost while it goes"
    )
    p.add_argument("--port", type=int, default=8765, help="the --live port (0: any free one)")
    p.add_argument(
        "--realtime",
        action="store_true",
        help="with --live: pace the run to wall-clock time (otherwise it never waits)",
    )
    p = sub.add_parser("bench", help="step cost vs bare mj_step, whole runs' memory and start-up, sweeps")
    p.add_argument(
        "--steps",
        type=int,
        default=300_000,
        help="physics steps per measurement (long enough that the log writer's final drain is small beside the run)",
    )
    p.add_argument("--plain", action="store_true", help="also time the plain (readable) law")
    p.add_argument(
        "--law",
        dest="laws",
        action="append",
        default=None,
        metavar="LAW",
        help="a law to time per control step beside bare mj_step (repeat; default: pd "
        "and the example law of examples/laws/ in a checkout)",
    )
    p.add_argument(
        "--no-runs", action="store_true", help="skip the whole-run lines (peak RSS, time to first step, log size)"
    )
    p.add_argument("--long-arm", type=float, default=300.0, help="s, the long arm run (short: 10 s)")
    p.add_argument("--long-cart", type=float, default=20.0, help="s, the long cart run (short: 1 s)")
    p.add_argument("--no-sweep", action="store_true", help="skip the sweep line (all cores vs one)")
    p.add_argument("--sweep-rollouts", type=int, default=8, help="rollouts per sweep measurement")
    p.add_argument("--sweep-duration", type=float, default=60.0, help="seconds per sweep rollout")
    p.add_argument(
        "--read",
        nargs="?",
        const="",
        default=None,
        metavar="LOG",
        help="only time reading LOG back (info, plot, a 60 s render window, render "
        "--speed 60); without LOG, on a fresh 1 h arm run (minutes, 1.5 GB, temporary)",
    )
    p = sub.add_parser("sweep", help="run a study (grid, random, Monte-Carlo, variants) from a TOML spec")
    p.add_argument("spec", help="TOML spec (see docs/sweeps.md)")
    p.add_argument("--backend", choices=("local", "ray"), default="local")
    p.add_argument("--address", default=None, help="Ray cluster address (backend ray)")
    p.add_argument("--workers", type=int, default=None, help="parallel rollouts (default: all cores)")
    p.add_argument("--out", default=None, help="results folder (default: the spec's out)")
    p.add_argument("--duration", type=float, default=None, help="override the spec's duration")
    p.add_argument("--plot", action="store_true", help="summarise when done (plots, summary.md)")
    p.add_argument("--no-progress", action="store_true")

    p = sub.add_parser(
        "robustness",
        help="the scorecard: every law under perturbation families "
        "(noise, delay, lag, saturation, pushes, model error)",
    )
    _plant_arg(p)
    p.add_argument(
        "--laws",
        default=None,
        help="comma-separated: paper, theorem1, pd, computed-torque (default: these four), "
        "or any law as --law takes it (file.py:Class, module:Class, an entry point)",
    )
    p.add_argument(
        "--quick", action="store_true", help="3 levels x 2 seeds, 20 s arm runs (into runs/robustness/<plant>-quick)"
    )
    p.add_argument(
        "--seeds",
        type=int,
        default=None,
        help="seeds per level of a stochastic family (default 8, --quick 2); fewer seeds "
        "are a subset of more, so a later run with more reuses these rollouts",
    )
    p.add_argument("--backend", choices=("local", "ray"), default="local")
    p.add_argument("--address", default=None, help="Ray cluster address (backend ray)")
    p.add_argument("--workers", type=int, default=None, help="parallel rollouts (default: all cores)")
    p.add_argument("--out", default=None, help="folder (default runs/robustness/<plant>)")
    p.add_argument(
        "--duration",
        type=float,
        default=None,
        help="shorter rollouts for a smoke test (the task's criteria judge them as they are)",
    )
    p.add_argument("--no-progress", action="store_true")

    p = sub.add_parser(
        "study",
        help="a measurement study: cart-numerics (the cart's integrator, contacts and solver: cost against accuracy)",
    )
    p.add_argument("name", choices=("cart-numerics",))
    p.add_argument("--quick", action="store_true", help="two settings, short runs (a smoke test)")
    p.add_argument("--out", default=None, help="folder (default runs/<name>, -quick with --quick)")

    p = sub.add_parser("summarize", help="plots and summary.md of a sweep's results folder")
    p.add_argument("out", help="the sweep's results folder")

    p = sub.add_parser("render", help="render a run log to an mp4 video (headless)")
    p.add_argument("log", help="path to log.mcap")
    p.add_argument("-o", "--output", default=None, help="video path (default: video.mp4 beside the log)")
    p.add_argument("--force", action="store_true", help="overwrite the video if it exists (else: refused)")
    p.add_argument("--fps", type=float, default=30.0)
    p.add_argument("--width", type=int, default=640)
    p.add_argument("--height", type=int, default=480)
    p.add_argument("--camera", default=None, help="camera name (default: top for the arm, follow for the cart)")
    p.add_argument(
        "--quality",
        choices=("fast", "full"),
        default="fast",
        help="fast: no shadows/reflections/multisampling (default); full: the model's visuals",
    )
    p.add_argument("--no-progress", action="store_true")
    p.add_argument(
        "--allow-partial",
        action="store_true",
        help="accept a truncated log (a killed run) and use the whole steps it holds",
    )
    _window_args(p)
    p.add_argument(
        "--speed",
        type=float,
        default=1.0,
        help="simulated seconds per video second (default 1: real time; 60: an hour in a minute)",
    )

    p = sub.add_parser(
        "info",
        help="what a log holds: duration, rate, topics, how the run ended, "
        "headline metrics, config changed from the preset",
    )
    p.add_argument("log", help="path to log.mcap (or a .partial)")

    p = sub.add_parser("plot", help="the paper's figures from one or several logs of one plant")
    p.add_argument("logs", nargs="+", help="log.mcap paths (overlaid)")
    p.add_argument("-o", "--out", default=None, help="output folder (default: figures/ beside the first log)")
    p.add_argument(
        "--force", action="store_true", help="overwrite figures of the same names in the folder (else: refused)"
    )
    p.add_argument("--label", action="append", default=None, help="legend label per log (repeat)")
    p.add_argument(
        "--format", dest="formats", action="append", default=None, help="png, pdf or svg (repeat; default png and pdf)"
    )
    p.add_argument(
        "--allow-partial",
        action="store_true",
        help="accept truncated logs (killed runs) and use the whole steps they hold",
    )
    _window_args(p)

    p = sub.add_parser(
        "config", help="print the resolved config: every --set key with its value, default, allowed values and unit"
    )
    _plant_arg(p)
    p.add_argument(
        "--preset",
        default="default",
        help="default, paper-literal (arm also: theorem1; cart also: pd, computed-torque)",
    )
    _law_arg(p)
    p.add_argument(
        "--set",
        dest="overrides",
        action="append",
        default=[],
        metavar="KEY=VALUE",
        help="override a config field (as for run)",
    )
    p.add_argument("--json", action="store_true", help="the resolved config as JSON (config.json's form)")

    p = sub.add_parser("layout", help="write the Foxglove layout (3D scene and plots) for a plant's logs")
    p.add_argument(
        "plant",
        nargs="?",
        choices=PLANT_NAMES,
        metavar="{" + ",".join(PLANT_NAMES) + "}",
        help="the plant (default: both, as <name>-<plant>.json)",
    )
    p.add_argument(
        "-o",
        "--output",
        default="foxglove-layout.json",
        help="layout file (with both plants: <stem>-<plant>.json beside it)",
    )
    p.add_argument("--force", action="store_true", help="overwrite the layout file(s) if they exist (else: refused)")

    p = sub.add_parser(
        "pictures", help="the README's images from fresh runs (a frame of each plant, the tracking and travel figures)"
    )
    p.add_argument("-o", "--out", default="docs/images", help="folder (default docs/images)")

    p = sub.add_parser("laws", help="the laws the registry knows (built-in and installed), and how to name your own")
    p = sub.add_parser(
        "check-law",
        help="is a law consistent? its interface, finite torques, reset, "
        "and its compiled step against its readable one",
    )
    p.add_argument("law", help="as --law takes it")
    p.add_argument("--plant", default="manipulator", choices=PLANT_NAMES)
    p.add_argument(
        "--set", dest="overrides", action="append", default=[], metavar="law.NAME=VALUE", help="a parameter of the law"
    )
    p = sub.add_parser(
        "leaderboard",
        help="every scorecard under runs/robustness (or FOLDERS) in one "
        "ranked table (markdown, csv) and a figure per plant",
    )
    p.add_argument("folders", nargs="*", help="scorecard folders or folders holding them (default runs/robustness)")
    p.add_argument("-o", "--out", default=None, help="folder to write (default runs/leaderboard)")
    p.add_argument("--force", action="store_true", help="replace an earlier leaderboard there")

    p = sub.add_parser("report", help="run the presets and write runs/report/REPORT.md")
    p.add_argument("--out", default="runs/report")
    p.add_argument("--quick", action="store_true", help="short runs (for tests), not the paper's durations")
    p.add_argument("--no-progress", action="store_true")
    return parser


def main(argv: list[str] | None = None) -> int:
    parser = build_parser()
    args = parser.parse_args(argv)
    if args.version:
        from umsnn_mj import __version__

        print(__version__)
        return 0
    if args.command is None:
        parser.print_help()
        return 2
    from umsnn_mj.errors import (
        SIGNAL_EXIT,
        raise_on_signals,
        signal_exit_code,
        signame_of,
    )

    old = raise_on_signals()  # SIGTERM, SIGHUP: stop as Ctrl-C does (data kept, 143 / 129)
    stopped = set(SIGNAL_EXIT.values())
    try:
        rc = _dispatch(args)
        if argv is None and rc in stopped:
            _exit_now(rc)
        return rc
    except UmsnnError as exc:
        print(f"umsnn-mj {args.command}: error: {exc}", file=sys.stderr)
        if argv is None and exc.exit_code in stopped:
            _exit_now(exc.exit_code)
        return exc.exit_code
    except KeyboardInterrupt as exc:
        print(f"umsnn-mj {args.command}: stopped by {signame_of(exc)}", file=sys.stderr)
        if argv is None:  # the command line: everything is written; exit now, not after the
            _exit_now(signal_exit_code(exc))  # interpreter's teardown (over a second here)
        return signal_exit_code(exc)
    except OSError as exc:
        text = _os_error_line(exc)
        if text is None:
            raise
        print(f"umsnn-mj {args.command}: error: {text}", file=sys.stderr)
        return 2
    finally:
        import signal

        for name, h in old.items():
            # from the command line the work is over and written: a signal during the
            # interpreter's teardown changes nothing, so it is not let to kill the process
            signal.signal(getattr(signal, name), signal.SIG_IGN if argv is None else h)
        if argv is None:
            signal.signal(signal.SIGINT, signal.SIG_IGN)


def _exit_now(code: int) -> None:
    import os

    for f in (sys.stdout, sys.stderr):
        try:
            f.flush()
        except (OSError, ValueError):
            pass
    os._exit(code)


def _os_error_line(exc: OSError) -> str | None:
    """One line for a file-system error a user can fix (full disk, read-only, a file where a
    folder belongs, ...), naming the path; None for anything else (a bug: its traceback)."""
    import errno

    from umsnn_mj.errors import os_error_text

    fixable = {
        errno.ENOSPC,
        errno.EDQUOT,
        errno.EROFS,
        errno.EACCES,
        errno.EPERM,
        errno.ENOTDIR,
        errno.EISDIR,
        errno.EEXIST,
        errno.ENOENT,
        errno.EFBIG,
        errno.ENAMETOOLONG,
    }
    if exc.errno not in fixable:
        return None
    where = f"{exc.filename}: " if exc.filename else ""
    return f"{where}{os_error_text(exc)}; choose another path or free the disk, then rerun"


def _dispatch(args) -> int:
    if args.command == "crosscheck":
        _check_seed(args.seed)
        from umsnn_mj.crosscheck import crosscheck_cli
        from umsnn_mj.plants import get_plant

        for name in args.plant:
            get_plant(name)
        if args.json:  # checked before the work, not after it
            from umsnn_mj.errors import check_output_file

            check_output_file(args.json, force=True, what="--json file")
        return crosscheck_cli(
            plants=args.plant or list(PLANT_NAMES), json_path=args.json, n_states=args.states, seed=args.seed
        )
    if getattr(args, "law", None) and args.command in ("run", "config"):
        args.overrides.insert(0, f"law={args.law}")
    if args.command == "run":
        from umsnn_mj.sim.run import run_cli

        if args.mjcf:
            _check_mjcf_path(args.mjcf)
            args.overrides.append(f"mjcf={args.mjcf}")
        if args.mjcf_params:
            args.overrides.append("mjcf_params=true")
        if args.no_scene:
            args.overrides.append("log.scene=false")
        if args.realtime and not args.live:
            from umsnn_mj.errors import ConfigError

            raise ConfigError("--realtime paces a --live run: add --live")
        live = {"port": args.port, "realtime": args.realtime} if args.live else None
        return run_cli(
            plant=args.plant,
            preset=args.preset,
            overrides=args.overrides,
            duration=args.duration,
            seed=args.seed,
            out=args.out,
            progress=not args.no_progress,
            video=args.video,
            log_rate=args.log_rate,
            live=live,
        )
    if args.command == "bench" and args.read is not None:
        from umsnn_mj.log.bench import bench_read

        bench_read(args.read or None)
        return 0
    if args.command == "bench":
        from umsnn_mj.bench import bench_cli
        from umsnn_mj.errors import ConfigError

        for flag, v in (("--steps", args.steps), ("--sweep-rollouts", args.sweep_rollouts)):
            if v < 1:
                raise ConfigError(f"{flag} {v}: an integer >= 1")
        for flag, v in (
            ("--long-arm", args.long_arm),
            ("--long-cart", args.long_cart),
            ("--sweep-duration", args.sweep_duration),
        ):
            if not (v > 0):
                raise ConfigError(f"{flag} {v:g}: a positive number of seconds")
        rc = bench_cli(
            steps=args.steps,
            plain=args.plain,
            processes=not args.no_runs,
            long={"manipulator": args.long_arm, "vibro-cart": args.long_cart},
            laws=args.laws,
        )
        if not args.no_sweep:
            from umsnn_mj.studies.sweep import bench_sweep

            bench_sweep(args.sweep_rollouts, args.sweep_duration)
        return rc
    if args.command == "sweep":
        from umsnn_mj.studies.sweep import sweep_cli

        return sweep_cli(
            args.spec,
            backend=args.backend,
            address=args.address,
            workers=args.workers,
            plot=args.plot,
            out=args.out,
            progress=not args.no_progress,
            duration=args.duration,
        )
    if args.command == "robustness":
        from umsnn_mj.studies.robustness import robustness_cli

        laws = None
        if args.laws is not None:
            laws = [x.strip() for x in args.laws.split(",")]
            if not all(laws):
                from umsnn_mj.errors import ConfigError

                raise ConfigError(
                    f"--laws {args.laws!r}: a comma-separated list of law names "
                    "(paper, theorem1, pd, computed-torque), none empty"
                )
        return robustness_cli(
            plant=args.plant,
            laws=laws,
            quick=args.quick,
            backend=args.backend,
            address=args.address,
            workers=args.workers,
            out=args.out,
            progress=not args.no_progress,
            duration=args.duration,
            seeds=args.seeds,
        )
    if args.command == "study":
        from umsnn_mj.studies.cart_numerics import study_cli

        return study_cli(quick=args.quick, out=args.out)
    if args.command == "summarize":
        from umsnn_mj.studies.sweep import summarize_cli

        return summarize_cli(args.out)
    if args.command == "render":
        from pathlib import Path

        from umsnn_mj.errors import check_output_file
        from umsnn_mj.viz.video import format_render_stats, render_file

        out = args.output or str(Path(args.log).with_name("video.mp4"))
        check_output_file(out, force=args.force, what="video")
        _check_log(args.log, args.allow_partial, fps=args.fps, start=args.start, end=args.end, speed=args.speed)
        stats = render_file(
            args.log,
            out,
            fps=args.fps,
            width=args.width,
            height=args.height,
            camera=args.camera,
            fast=args.quality == "fast",
            progress=not args.no_progress,
            start=args.start,
            end=args.end,
            speed=args.speed,
        )
        print(format_render_stats(stats))
        return 0
    if args.command == "plot":
        from pathlib import Path

        from umsnn_mj.errors import check_output_dir
        from umsnn_mj.viz.figures import plot_files

        out = args.out or str(Path(args.logs[0]).with_name("figures"))
        check_output_dir(out, what="figure folder")
        plants = [_check_log(p, args.allow_partial) for p in args.logs]
        _check_figures(plants, Path(out), args.formats or ("png", "pdf"), args.force)
        written = plot_files(
            args.logs,
            out,
            formats=tuple(args.formats or ("png", "pdf")),
            labels=args.label,
            start=args.start,
            end=args.end,
        )
        for w in written:
            print(w)
        return 0
    if args.command == "info":
        from umsnn_mj.log.info import format_info, log_info

        print(format_info(log_info(args.log)))
        return 0
    if args.command == "config":
        from umsnn_mj.sim.describe import config_cli

        return config_cli(plant=args.plant, preset=args.preset, overrides=args.overrides, as_json=args.json)
    if args.command == "layout":
        from pathlib import Path

        from umsnn_mj.errors import check_output_file
        from umsnn_mj.viz.layout import write_layout

        out = Path(args.output)
        plants = [args.plant] if args.plant else list(PLANT_NAMES)
        paths = [
            out if len(plants) == 1 else out.with_name(f"{out.stem}-{plant}{out.suffix or '.json'}") for plant in plants
        ]
        for path in paths:
            check_output_file(path, force=args.force, what="layout")
        for plant, path in zip(plants, paths):
            print(write_layout(path, plant))
        return 0
    if args.command == "pictures":
        from umsnn_mj.viz.pictures import make_pictures

        for p in make_pictures(args.out):
            print(p)
        return 0
    if args.command == "laws":
        from umsnn_mj.control.registry import laws_cli

        return laws_cli()
    if args.command == "check-law":
        from umsnn_mj.control.base import check_law_cli

        return check_law_cli(args.law, plant=args.plant, overrides=args.overrides)
    if args.command == "leaderboard":
        from umsnn_mj.studies.leaderboard import leaderboard_cli

        return leaderboard_cli(args.folders, out=args.out, force=args.force)
    if args.command == "report":
        from umsnn_mj.viz.report import report_cli

        return report_cli(out=args.out, quick=args.quick, progress=not args.no_progress)
    raise AssertionError(args.command)


def _check_mjcf_path(path: str) -> None:
    from umsnn_mj.errors import ConfigError

    try:
        path.encode("utf-8")
    except UnicodeEncodeError:
        raise ConfigError(
            f"--mjcf {path.encode('utf-8', 'surrogateescape')!r}: the path is not "
            "UTF-8, which MuJoCo cannot open; rename the file"
        ) from None


def _check_seed(seed) -> None:
    from umsnn_mj.errors import ConfigError

    if seed is not None and not (0 <= seed < 2**32):
        raise ConfigError(f"--seed {seed}: an integer in [0, 2**32)")


def _check_log(path, allow_partial: bool, *, fps=None, start=None, end=None, speed=1.0) -> str:
    """Refuse (one line) a truncated log (a killed run) unless the user accepts it, a log whose
    attached MJCF is another plant's, and (with ``fps``) a render of more than MAX_FRAMES frames.
    Reads the file's summary and attachments only; returns the log's plant."""
    from umsnn_mj.errors import LogError
    from umsnn_mj.log import open_log

    with open_log(path) as lf:
        if not (lf.indexed or allow_partial):
            span = lf.time_range()  # from the chunks' headers: no decoding
            held = f"samples from t = {span[0]:.3f} to {span[1]:.3f} s" if span else "no whole chunk"
            raise LogError(
                f"log {path} is truncated (no footer: a killed run?); it holds {held}: pass --allow-partial to use them"
            )
        check_log_plant(lf)
        if fps is not None:
            _check_frames(lf.time_range(), fps, start=start, end=end, speed=speed)
        return lf.plant


def check_log_plant(log) -> None:
    """Refuse (LogError) a log whose metadata names one plant while its attached MJCF is
    another's (a relabelled or edited log would otherwise be drawn as the wrong plant)."""
    import mujoco

    from umsnn_mj.errors import LogError, ModelError
    from umsnn_mj.plants import get_plant

    xmls = {k: v for k, v in log.attachments.items() if k.endswith(".xml")}
    if not xmls or log.plant not in PLANT_NAMES:
        return
    name, xml = next(iter(xmls.items()))
    try:
        model = mujoco.MjModel.from_xml_string(xml.decode("utf-8", "replace"))
    except ValueError:
        raise LogError(f"log {log.path}: its attached MJCF {name} does not compile") from None
    try:
        get_plant(log.plant).addresses(model)
    except ModelError as exc:
        others = [p for p in PLANT_NAMES if p != log.plant]
        fits = []
        for other in others:
            try:
                get_plant(other).addresses(model)
                fits.append(other)
            except ModelError:
                pass
        what = f"a {fits[0]} model" if fits else "not a model of this plant"
        raise LogError(
            f"log {log.path} says plant {log.plant} but its attached MJCF {name} is "
            f"{what} ({exc}): the log was relabelled or edited; use the log as written"
        ) from None


MAX_FRAMES = 1_000_000  # a video of more frames (9 h at 30 fps) is refused before rendering


def _check_frames(time_range, fps: float, *, start=None, end=None, speed=1.0) -> None:
    from umsnn_mj.errors import ConfigError

    if not (fps > 0):
        raise ConfigError(f"--fps {fps:g}: a positive number of frames per second")
    if not (speed > 0):
        raise ConfigError(f"--speed {speed:g}: simulated seconds per video second, > 0")
    t0, t1 = time_range if time_range else (0.0, 0.0)
    t0, t1 = max(t0, start) if start is not None else t0, min(t1, end) if end is not None else t1
    span = max(0.0, t1 - t0) / speed
    n = int(span * fps) + 1
    if n > MAX_FRAMES:
        raise ConfigError(
            f"--fps {fps:g} over the log's {span:g} s is {n} frames, more than the "
            f"limit of {MAX_FRAMES}: use a lower --fps"
        )


def _check_figures(plants, out, formats, force: bool) -> None:
    """Refuse figure files that exist in ``out`` (the names plot_files writes) unless ``force``."""
    from umsnn_mj.errors import ConfigError
    from umsnn_mj.viz.figures import figure_specs

    if force or not out.is_dir() or not plants:
        return
    try:
        specs = figure_specs(plants[0])
    except UmsnnError:  # an unknown plant: plot_logs says so in its own words
        return
    for spec in specs:
        for fmt in formats:
            p = out / f"{spec.stem}.{str(fmt).lower().lstrip('.')}"
            if p.exists():
                raise ConfigError(f"figure {p} exists: choose another -o or pass --force to overwrite the figures")


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
