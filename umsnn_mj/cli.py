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


def build_parser() -> argparse.ArgumentParser:
    parser = _Parser(prog="umsnn-mj", description=DESCRIPTION, epilog=EPILOG,
                     formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--version", action="store_true", help="print the version and exit")
    sub = parser.add_subparsers(dest="command", parser_class=_Parser)

    p = sub.add_parser("crosscheck", help="check that MuJoCo and the paper's equations agree")
    # no `choices` here: argparse checks an empty nargs="*" list against them; get_plant()
    # rejects unknown names with a one-line error naming the allowed plants
    p.add_argument("plant", nargs="*", metavar="{" + ",".join(PLANT_NAMES) + "}")
    p.add_argument("--json", metavar="PATH", help="also write the figures as JSON to PATH")
    p.add_argument("--states", type=int, default=200, help="random states per comparison (>= 100)")
    p.add_argument("--seed", type=int, default=0)
    p = sub.add_parser("run", help="run the adaptive NN controller in closed loop, log every step")
    _plant_arg(p)
    p.add_argument("--preset", default="default", help="default, paper-literal (arm also: theorem1; cart also: pd, computed-torque)")
    p.add_argument("--set", dest="overrides", action="append", default=[], metavar="KEY=VALUE",
                   help="override a config field, e.g. controller.K1=3, params.a2=0, sim.timestep=1e-4")
    p.add_argument("--duration", type=float, help="simulated seconds (sim.duration)")
    p.add_argument("--log-rate", metavar="HZ",
                   help="samples per second in the log (log.rate_hz; default 1000; 'full' = every "
                        "control step); metrics always use every step")
    p.add_argument("--seed", type=int, help="seed (recorded; used by randomised studies)")
    p.add_argument("--out", help="run directory (default runs/<timestamp>-<plant>-<preset>; "
                                 "'.partial' while running, '.incomplete' if stopped early)")
    p.add_argument("--mjcf", help="run on your own MJCF of the plant (same joint/body names)")
    p.add_argument("--no-progress", action="store_true", help="no progress bar")
    p.add_argument("--video", action="store_true", help="also render video.mp4 from the log")
    p.add_argument("--no-scene", action="store_true",
                   help="leave the Foxglove 3D scene (/tf, /scene) out of the log (log.scene=false)")
    p.add_argument("--live", action="store_true",
                   help="serve the run to Foxglove over a WebSocket on localhost while it goes")
    p.add_argument("--port", type=int, default=8765, help="the --live port (0: any free one)")
    p.add_argument("--realtime", action="store_true",
                   help="with --live: pace the run to wall-clock time (otherwise it never waits)")
    p = sub.add_parser("bench", help="step cost vs bare mj_step, whole runs' memory and start-up, sweeps")
    p.add_argument("--steps", type=int, default=300_000,
                   help="physics steps per measurement (long enough that the log writer's final "
                        "drain is small beside the run)")
    p.add_argument("--plain", action="store_true", help="also time the plain (readable) law")
    p.add_argument("--no-runs", action="store_true",
                   help="skip the whole-run lines (peak RSS, time to first step, log size)")
    p.add_argument("--long-arm", type=float, default=300.0, help="s, the long arm run (short: 10 s)")
    p.add_argument("--long-cart", type=float, default=20.0, help="s, the long cart run (short: 1 s)")
    p.add_argument("--no-sweep", action="store_true", help="skip the sweep line (all cores vs one)")
    p.add_argument("--sweep-rollouts", type=int, default=8, help="rollouts per sweep measurement")
    p.add_argument("--sweep-duration", type=float, default=60.0, help="seconds per sweep rollout")
    p = sub.add_parser("sweep", help="run a study (grid, random, Monte-Carlo, variants) from a TOML spec")
    p.add_argument("spec", help="TOML spec (see README, 'Sweep specs')")
    p.add_argument("--backend", choices=("local", "ray"), default="local")
    p.add_argument("--address", default=None, help="Ray cluster address (backend ray)")
    p.add_argument("--workers", type=int, default=None, help="parallel rollouts (default: all cores)")
    p.add_argument("--out", default=None, help="results folder (default: the spec's out)")
    p.add_argument("--duration", type=float, default=None, help="override the spec's duration")
    p.add_argument("--plot", action="store_true", help="summarise when done (plots, summary.md)")
    p.add_argument("--no-progress", action="store_true")

    p = sub.add_parser("robustness", help="the scorecard: every law under perturbation families "
                                          "(noise, delay, lag, saturation, pushes, model error)")
    _plant_arg(p)
    p.add_argument("--laws", default=None,
                   help="comma-separated: paper, theorem1, pd, computed-torque (default: all)")
    p.add_argument("--quick", action="store_true",
                   help="3 levels x 2 seeds, 20 s arm runs (into runs/robustness/<plant>-quick)")
    p.add_argument("--seeds", type=int, default=None,
                   help="seeds per level of a stochastic family (default 8, --quick 2); fewer seeds "
                        "are a subset of more, so a later run with more reuses these rollouts")
    p.add_argument("--backend", choices=("local", "ray"), default="local")
    p.add_argument("--address", default=None, help="Ray cluster address (backend ray)")
    p.add_argument("--workers", type=int, default=None, help="parallel rollouts (default: all cores)")
    p.add_argument("--out", default=None, help="folder (default runs/robustness/<plant>)")
    p.add_argument("--duration", type=float, default=None,
                   help="shorter rollouts for a smoke test (the task's criteria judge them as they are)")
    p.add_argument("--no-progress", action="store_true")

    p = sub.add_parser("study", help="a measurement study: cart-numerics (the cart's integrator, "
                                     "contacts and solver: cost against accuracy)")
    p.add_argument("name", choices=("cart-numerics",))
    p.add_argument("--quick", action="store_true", help="two settings, short runs (a smoke test)")
    p.add_argument("--out", default=None, help="folder (default runs/<name>, -quick with --quick)")

    p = sub.add_parser("summarize", help="plots and summary.md of a sweep's results folder")
    p.add_argument("out", help="the sweep's results folder")

    p = sub.add_parser("render", help="render a run log to an mp4 video (headless)")
    p.add_argument("log", help="path to log.mcap")
    p.add_argument("-o", "--output", default=None, help="video path (default: video.mp4 beside the log)")
    p.add_argument("--fps", type=float, default=30.0)
    p.add_argument("--width", type=int, default=640)
    p.add_argument("--height", type=int, default=480)
    p.add_argument("--camera", default=None, help="camera name (default: top for the arm, follow for the cart)")
    p.add_argument("--quality", choices=("fast", "full"), default="fast",
                   help="fast: no shadows/reflections/multisampling (default); full: the model's visuals")
    p.add_argument("--no-progress", action="store_true")
    p.add_argument("--allow-partial", action="store_true",
                   help="accept a truncated log (a killed run) and use the whole steps it holds")

    p = sub.add_parser("plot", help="the paper's figures from one or several logs of one plant")
    p.add_argument("logs", nargs="+", help="log.mcap paths (overlaid)")
    p.add_argument("-o", "--out", default=None, help="output folder (default: figures/ beside the first log)")
    p.add_argument("--label", action="append", default=None, help="legend label per log (repeat)")
    p.add_argument("--format", dest="formats", action="append", default=None,
                   help="png, pdf or svg (repeat; default png and pdf)")
    p.add_argument("--allow-partial", action="store_true",
                   help="accept truncated logs (killed runs) and use the whole steps they hold")

    p = sub.add_parser("config", help="print the resolved config: every --set key with its value, "
                                      "default, allowed values and unit")
    _plant_arg(p)
    p.add_argument("--preset", default="default", help="default, paper-literal (arm also: theorem1; cart also: pd, computed-torque)")
    p.add_argument("--set", dest="overrides", action="append", default=[], metavar="KEY=VALUE",
                   help="override a config field (as for run)")
    p.add_argument("--json", action="store_true", help="the resolved config as JSON (config.json's form)")

    p = sub.add_parser("layout", help="write the Foxglove layout (3D scene and plots) for a plant's logs")
    p.add_argument("plant", nargs="?", choices=PLANT_NAMES, metavar="{" + ",".join(PLANT_NAMES) + "}",
                   help="the plant (default: both, as <name>-<plant>.json)")
    p.add_argument("-o", "--output", default="foxglove-layout.json",
                   help="layout file (with both plants: <stem>-<plant>.json beside it)")

    p = sub.add_parser("pictures", help="the README's images from fresh runs (a frame of each "
                                        "plant, the tracking and travel figures)")
    p.add_argument("-o", "--out", default="docs/images", help="folder (default docs/images)")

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
    try:
        return _dispatch(args)
    except UmsnnError as exc:
        print(f"umsnn-mj {args.command}: error: {exc}", file=sys.stderr)
        return exc.exit_code
    except KeyboardInterrupt:
        print(f"umsnn-mj {args.command}: interrupted", file=sys.stderr)
        return 130


def _dispatch(args) -> int:
    if args.command == "crosscheck":
        from umsnn_mj.crosscheck import crosscheck_cli

        from umsnn_mj.plants import get_plant

        for name in args.plant:
            get_plant(name)
        return crosscheck_cli(plants=args.plant or list(PLANT_NAMES), json_path=args.json,
                              n_states=args.states, seed=args.seed)
    if args.command == "run":
        from umsnn_mj.sim.run import run_cli

        if args.mjcf:
            args.overrides.append(f"mjcf={args.mjcf}")
        if args.no_scene:
            args.overrides.append("log.scene=false")
        if args.realtime and not args.live:
            from umsnn_mj.errors import ConfigError

            raise ConfigError("--realtime paces a --live run: add --live")
        live = {"port": args.port, "realtime": args.realtime} if args.live else None
        return run_cli(plant=args.plant, preset=args.preset, overrides=args.overrides,
                       duration=args.duration, seed=args.seed, out=args.out,
                       progress=not args.no_progress, video=args.video, log_rate=args.log_rate,
                       live=live)
    if args.command == "bench":
        from umsnn_mj.bench import bench_cli

        rc = bench_cli(steps=args.steps, plain=args.plain, processes=not args.no_runs,
                       long={"manipulator": args.long_arm, "vibro-cart": args.long_cart})
        if not args.no_sweep:
            from umsnn_mj.studies.sweep import bench_sweep

            bench_sweep(args.sweep_rollouts, args.sweep_duration)
        return rc
    if args.command == "sweep":
        from umsnn_mj.studies.sweep import sweep_cli

        return sweep_cli(args.spec, backend=args.backend, address=args.address, workers=args.workers,
                         plot=args.plot, out=args.out, progress=not args.no_progress,
                         duration=args.duration)
    if args.command == "robustness":
        from umsnn_mj.studies.robustness import robustness_cli

        laws = [x.strip() for x in args.laws.split(",") if x.strip()] if args.laws else None
        return robustness_cli(plant=args.plant, laws=laws, quick=args.quick, backend=args.backend,
                              address=args.address, workers=args.workers, out=args.out,
                              progress=not args.no_progress, duration=args.duration, seeds=args.seeds)
    if args.command == "study":
        from umsnn_mj.studies.cart_numerics import study_cli

        return study_cli(quick=args.quick, out=args.out)
    if args.command == "summarize":
        from umsnn_mj.studies.sweep import summarize_cli

        return summarize_cli(args.out)
    if args.command == "render":
        from pathlib import Path

        from umsnn_mj.viz.video import format_render_stats, render_log

        log = _read_whole_log(args.log, args.allow_partial)
        out = args.output or str(Path(args.log).with_name("video.mp4"))
        stats = render_log(log, out, fps=args.fps, width=args.width, height=args.height,
                           camera=args.camera, fast=args.quality == "fast",
                           progress=not args.no_progress)
        print(format_render_stats(stats))
        return 0
    if args.command == "plot":
        from pathlib import Path

        from umsnn_mj.viz.figures import plot_logs

        logs = [_read_whole_log(p, args.allow_partial) for p in args.logs]
        out = args.out or str(Path(args.logs[0]).with_name("figures"))
        written = plot_logs(logs, out, formats=tuple(args.formats or ("png", "pdf")),
                            labels=args.label)
        for w in written:
            print(w)
        return 0
    if args.command == "config":
        from umsnn_mj.sim.describe import config_cli

        return config_cli(plant=args.plant, preset=args.preset, overrides=args.overrides,
                          as_json=args.json)
    if args.command == "layout":
        from pathlib import Path

        from umsnn_mj.viz.layout import write_layout

        out = Path(args.output)
        plants = [args.plant] if args.plant else list(PLANT_NAMES)
        for plant in plants:
            path = out if len(plants) == 1 else out.with_name(f"{out.stem}-{plant}{out.suffix or '.json'}")
            print(write_layout(path, plant))
        return 0
    if args.command == "pictures":
        from umsnn_mj.viz.pictures import make_pictures

        for p in make_pictures(args.out):
            print(p)
        return 0
    if args.command == "report":
        from umsnn_mj.viz.report import report_cli

        return report_cli(out=args.out, quick=args.quick, progress=not args.no_progress)
    raise AssertionError(args.command)


def _read_whole_log(path, allow_partial: bool):
    """read_log, refusing a truncated log (a killed run) unless the user accepts it."""
    from umsnn_mj.errors import LogError
    from umsnn_mj.log import read_log

    log = read_log(path)
    if not log.complete and not allow_partial:
        n = len(log.topics.get("/state", {}).get("t", ()))
        raise LogError(f"log {path} is truncated (no footer: a killed run?); it holds {n} whole "
                       f"steps: pass --allow-partial to use them")
    return log


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
