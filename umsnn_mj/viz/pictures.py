"""``umsnn-mj pictures``: the README's images, regenerated from fresh runs.

Runs the default preset of each plant (the arm 60 s, the cart one 6.6 s cycle) into a
temporary folder, renders one frame of each from its log (full visuals, the video's
camera, ghost and overlay), and draws the paper's tracking figure of the arm and the
cart's travel figure. Writes ``manipulator.png``, ``vibro-cart.png``,
``fig03_tracking.png`` and ``fig11_cart_position.png`` into the output folder
(``docs/images``).
"""

from __future__ import annotations

import shutil
import tempfile
from pathlib import Path

FRAMES = {"manipulator": 9.0, "vibro-cart": 5.45}  # s: the arm mid-swing; the cart's fast return
CAMERAS = {"manipulator": "oblique", "vibro-cart": "follow"}


def make_pictures(
    out: str | Path = "docs/images", *, width: int = 640, height: int = 480, progress: bool = False
) -> list[Path]:
    import imageio.v3 as iio
    import numpy as np

    from umsnn_mj.log import read_log
    from umsnn_mj.plants import get_plant
    from umsnn_mj.sim.run import resolve_config, run_to_dir
    from umsnn_mj.viz.figures import plot_logs
    from umsnn_mj.viz.video import LogScene, _Overlay, _overlay_lines, _streams

    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    written = []
    with tempfile.TemporaryDirectory() as tmp:
        for plant, t_frame in FRAMES.items():
            cfg = resolve_config(plant, "default", ["log.scene=false"])
            run_dir, _, _ = run_to_dir(cfg, out=Path(tmp) / plant, progress=progress)
            log = read_log(run_dir / "log.mcap")
            fps = 30.0
            s = _streams(log, fps)
            k = int(np.argmin(np.abs(s.t_frames - t_frame)))
            scene = LogScene(log, width=width, height=height, fast=False, camera=CAMERAS[plant])
            try:
                scene.set_start(s.q0)
                frame = scene.render(s.q[k], None if s.q_d is None else s.q_d[k]).copy()
                _Overlay(width, height).draw(frame, _overlay_lines(plant, "default", k, s, s.q[k], scene.plant.labels))
            finally:
                scene.close()
            path = out / f"{plant}.png"
            iio.imwrite(path, frame)
            written.append(path)
            stem = get_plant(plant).headline_figure
            figs = plot_logs([log], Path(tmp) / f"{plant}-figures", formats=("png",))
            fig = next(p for p in figs if p.stem == stem)
            shutil.copyfile(fig, out / f"{stem}.png")
            written.append(out / f"{stem}.png")
    return written
