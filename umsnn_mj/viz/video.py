"""Headless video of a logged run: render after simulating, from the logged states.

For each output frame the logged sample at or before the frame time is put into
``qpos`` (through :meth:`Plant.addresses`; every other coordinate, e.g. the cart's
vertical slide, stays at ``model.qpos0``), ``mj_forward`` computes the poses and
``mujoco.Renderer`` draws them. The frame shows

* the plant, as logged (``/state`` q);
* a translucent green *ghost* of the reference configuration (``/reference`` q_d),
  drawn from a second ``MjData`` whose moving geoms are added to the same scene
  with ``mjv_addGeoms``. The ghost is slightly thinner than the plant, so where
  the plant is on its reference the ghost hides inside it (no z-fighting) and it
  shows exactly where the two differ;
* for the cart, a red marker on the floor at its start position;
* overlay text: time, tracking error, torque (and for the cart the distance
  travelled), drawn with Pillow.

Nothing is simulated here and the controller is never touched: the log is the
only input. Encoding is x264 through imageio-ffmpeg's bundled ffmpeg (no system
ffmpeg needed) with fixed settings (:data:`X264_PARAMS`), written to a
``.partial`` name and renamed on success.

``fast=True`` (the default) turns off what dominates CPU rendering with Mesa
llvmpipe: shadow maps, reflections and multisampling, and samples textures from a
single mip level (:func:`cheap_texture_filter`).

Frames per second on this kind of machine: ``bench_render()``.
"""

from __future__ import annotations

import math
import os
import queue
import threading
import time
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from umsnn_mj.errors import ConfigError, LogError
from umsnn_mj.log.schema import RunLog
from umsnn_mj.plants import get_plant
from umsnn_mj.viz.gl import import_mujoco, make_renderer

DEFAULT_CAMERAS = {"manipulator": "top", "vibro-cart": "follow"}

GHOST_RGBA = (0.25, 1.0, 0.35, 0.5)  # reference q_d
GHOST_SCALE = 0.85  # ghost radii (box: half sizes) relative to the plant's: hidden where they coincide
START_RGBA = (0.95, 0.15, 0.15, 1.0)  # cart start marker

# Fixed, deterministic encoder settings (same frames -> same bytes).
X264_PARAMS = [
    "-preset",
    "veryfast",
    "-crf",
    "23",
    "-movflags",
    "+faststart",
    "-fflags",
    "+bitexact",
    "-flags:v",
    "+bitexact",
    "-map_metadata",
    "-1",
]

_EPS_T = 1e-9  # s: frame time k/fps counts as reached by a sample logged at k/fps - 1e-9


# ---------------------------------------------------------------------------
# frame timing
# ---------------------------------------------------------------------------


def frame_count(duration: float, fps: float) -> int:
    """floor(duration * fps) + 1 frames: t = 0, 1/fps, ..., up to and including the end."""
    if not (fps > 0) or not math.isfinite(fps):
        raise ConfigError(f"fps {fps!r}: must be a positive number")
    if not (duration >= 0):
        raise ConfigError(f"duration {duration!r}: must be >= 0")
    return int(math.floor(duration * fps + 1e-6)) + 1


def sample_indices(t_log: np.ndarray, t_frames: np.ndarray) -> np.ndarray:
    """Index of the last logged sample at or before each frame time (the first one before it)."""
    idx = np.searchsorted(t_log, t_frames + _EPS_T, side="right") - 1
    return np.clip(idx, 0, len(t_log) - 1)


def _ffill(a: np.ndarray) -> np.ndarray:
    """Rows with a non-finite entry take the last finite row (zeros before the first)."""
    a = np.asarray(a, dtype=float)
    ok = np.all(np.isfinite(a.reshape(len(a), -1)), axis=1)
    if ok.all():
        return a
    last = np.where(ok, np.arange(len(a)), -1)
    last = np.maximum.accumulate(last)
    out = np.where(last[:, None] >= 0, a[np.maximum(last, 0)].reshape(len(a), -1), 0.0)
    return out.reshape(a.shape)


# ---------------------------------------------------------------------------
# the scene
# ---------------------------------------------------------------------------


def _topic(log: RunLog, topic: str, field: str) -> tuple[np.ndarray, np.ndarray] | None:
    rec = log.topics.get(topic)
    if not rec or field not in rec or "t" not in rec or len(rec["t"]) == 0:
        return None
    return np.asarray(rec["t"], dtype=float), np.asarray(rec[field], dtype=float)


def _plant_of(log: RunLog):
    from umsnn_mj.plants import get_plant

    if not log.plant:
        raise LogError(f"log {log.path}: config has no 'plant'")
    return get_plant(log.plant)


def load_render_model(log: RunLog):
    """The MjModel to draw ``log`` with: its attached MJCF if it compiles, else the plant's default.

    The attachment is the MJCF the run used, so geometry (link lengths, rod length)
    matches the run; the fallback uses the plant's parameters from the config
    (``config["params"]``, when present) or the defaults.
    """
    import mujoco

    plant = _plant_of(log)
    for name, blob in sorted(log.attachments.items()):
        if not name.lower().endswith(".xml"):
            continue
        try:
            model = mujoco.MjModel.from_xml_string(blob.decode("utf-8"))
            plant.addresses(model)
            return model
        except Exception:
            continue
    params = None
    raw = log.config.get("params")
    if isinstance(raw, dict):
        import dataclasses

        names = {f.name for f in dataclasses.fields(plant.params_cls)}
        try:
            params = plant.params_cls(**{k: v for k, v in raw.items() if k in names})
        except Exception:
            params = None
    return plant.load_model(params)


def apply_fast_visuals(model, scene=None) -> None:
    """No multisampling (model, before the Renderer is made); no shadows, reflections (scene)."""
    import mujoco

    model.vis.quality.offsamples = 0
    if scene is not None:
        scene.flags[mujoco.mjtRndFlag.mjRND_SHADOW] = 0
        scene.flags[mujoco.mjtRndFlag.mjRND_REFLECTION] = 0


def cheap_texture_filter(renderer) -> bool:
    """Sample textures from one mip level (``GL_LINEAR_MIPMAP_NEAREST``) instead of blending two.

    On llvmpipe the floor's checker texture is about half the cost of a fast frame;
    this filter cuts the arm's frame by about 18 % CPU and changes pixels by 0.002
    levels on average. It reaches into the Renderer's GL context and MjrContext
    (private attributes), so it returns False and changes nothing when those are
    missing or PyOpenGL refuses.
    """
    ctx = getattr(renderer, "_mjr_context", None)
    glc = getattr(renderer, "_gl_context", None)
    if ctx is None or glc is None:
        return False
    try:
        from OpenGL import GL

        glc.make_current()
        for i in range(int(ctx.ntexture)):
            if int(ctx.textureType[i]) != 0:  # mjTEXTURE_2D only
                continue
            GL.glBindTexture(GL.GL_TEXTURE_2D, int(ctx.texture[i]))
            GL.glTexParameteri(GL.GL_TEXTURE_2D, GL.GL_TEXTURE_MIN_FILTER, GL.GL_LINEAR_MIPMAP_NEAREST)
        GL.glBindTexture(GL.GL_TEXTURE_2D, 0)
    except Exception:
        return False
    return True


class LogScene:
    """A model, two MjData (plant and reference ghost) and a Renderer for one log."""

    def __init__(
        self, log: RunLog, *, width: int, height: int, camera: str | None = None, fast: bool = True, ghost: bool = True
    ):
        mujoco = import_mujoco()
        self._mj = mujoco
        self.log = log
        self.plant = _plant_of(log)
        self.model = model = load_render_model(log)
        self.qadr, _ = self.plant.addresses(model)
        self.camera = camera or DEFAULT_CAMERAS.get(self.plant.name, "")
        if mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_CAMERA, self.camera) < 0:
            names = [model.camera(i).name for i in range(model.ncam)]
            raise ConfigError(f"camera {self.camera!r}: allowed {', '.join(names) or '(none)'}")
        model.vis.global_.offwidth = max(int(model.vis.global_.offwidth), width)
        model.vis.global_.offheight = max(int(model.vis.global_.offheight), height)
        if fast:
            apply_fast_visuals(model)
        self.renderer = make_renderer(model, height=height, width=width)
        if fast:
            apply_fast_visuals(model, self.renderer.scene)
            cheap_texture_filter(self.renderer)
        self.data = mujoco.MjData(model)
        self.ghost_data = mujoco.MjData(model) if ghost else None
        self._ghost_opt = mujoco.MjvOption()
        self._ghost_opt.sitegroup[:] = 0
        self._pert = mujoco.MjvPerturb()
        self.start_pos: np.ndarray | None = None

    def set_q(self, data, q) -> None:
        data.qpos[:] = self.model.qpos0
        data.qpos[self.qadr] = q
        data.qvel[:] = 0.0
        self._mj.mj_forward(self.model, data)

    def set_start(self, q0) -> None:
        """Remember where the non-collocated body (the cart) was at the first sample."""
        self.set_q(self.data, q0)
        jid = self._mj.mj_name2id(self.model, self._mj.mjtObj.mjOBJ_JOINT, self.plant.joints[1])
        self.start_pos = self.data.xpos[self.model.jnt_bodyid[jid]].copy()

    def render(self, q, q_d=None, *, out: np.ndarray | None = None) -> np.ndarray:
        mj = self._mj
        scene = self.renderer.scene
        self.set_q(self.data, q)
        self.renderer.update_scene(self.data, self.camera)
        if self.ghost_data is not None and q_d is not None:
            self.set_q(self.ghost_data, q_d)
            n0 = scene.ngeom
            mj.mjv_addGeoms(self.model, self.ghost_data, self._ghost_opt, self._pert, mj.mjtCatBit.mjCAT_DYNAMIC, scene)
            for i in range(n0, scene.ngeom):
                g = scene.geoms[i]
                g.rgba[:] = GHOST_RGBA
                g.segid = -1
                if g.type == mj.mjtGeom.mjGEOM_CAPSULE:  # radius only: the caps stay inside
                    g.size[0] *= GHOST_SCALE
                else:  # box, sphere, cylinder, ...: every half size
                    g.size[:] = np.asarray(g.size) * GHOST_SCALE
        if self.start_pos is not None and self.plant.cyclic:  # a plant that travels: where it began
            self._add_start_marker(scene)
        return self.renderer.render(out=out)

    def _add_start_marker(self, scene) -> None:
        mj = self._mj
        x0 = float(self.start_pos[0])
        marks = (  # (type, half sizes, centre): a floor strip across the track and a post
            (mj.mjtGeom.mjGEOM_BOX, [0.004, 0.12, 0.0005], [x0, 0.0, 0.0006]),
            (mj.mjtGeom.mjGEOM_CYLINDER, [0.005, 0.1, 0.0], [x0, 0.12, 0.1]),
        )
        for gtype, size, pos in marks:
            if scene.ngeom >= scene.maxgeom:
                return
            mj.mjv_initGeom(
                scene.geoms[scene.ngeom],
                gtype,
                np.array(size, float),
                np.array(pos, float),
                np.eye(3).ravel(),
                np.array(START_RGBA, np.float32),
            )
            scene.ngeom += 1

    def close(self) -> None:
        self.renderer.close()


# ---------------------------------------------------------------------------
# overlay text
# ---------------------------------------------------------------------------


class _Overlay:
    """Text in a darkened box at the top left of the frame.

    Pillow's FreeType text costs about 0.8 ms for four lines at 640x480, a tenth of
    the frame budget; so each character is rendered once into a grey mask and the
    lines are composed from these masks with numpy (no kerning; about 0.3 ms).
    """

    def __init__(self, width: int, height: int):
        from PIL import ImageFont

        self.size = max(9, int(round(height / 30)))
        try:
            self.font = ImageFont.load_default(size=self.size)
        except TypeError:  # Pillow < 10.1 without sized default font
            self.font = ImageFont.load_default()
        self.line = int(self.size * 1.3)
        self.pad = max(3, self.size // 3)
        self.box_w = min(width, int(self.size * 21))
        self._glyphs: dict[str, tuple[np.ndarray, float]] = {}

    def _glyph(self, ch: str) -> tuple[np.ndarray, float]:
        g = self._glyphs.get(ch)
        if g is None:
            from PIL import Image, ImageDraw

            adv = float(self.font.getlength(ch))
            img = Image.new("L", (int(math.ceil(adv)) + self.size // 2 + 2, self.line))
            ImageDraw.Draw(img).text((0, 0), ch, font=self.font, fill=255)
            g = self._glyphs[ch] = (np.asarray(img), adv)
        return g

    def mask(self, lines: list[str], height: int) -> np.ndarray:
        h = min(height, 2 * self.pad + self.line * len(lines))
        w = self.box_w
        m = np.zeros((h, w), np.uint8)
        for k, text in enumerate(lines):
            y = self.pad + k * self.line
            x = float(self.pad)
            for ch in text:
                g, adv = self._glyph(ch)
                xi = int(round(x))
                gw = min(g.shape[1], w - xi)
                gh = min(g.shape[0], h - y)
                if gw <= 0:
                    break
                if gh > 0 and ch != " ":
                    np.maximum(m[y : y + gh, xi : xi + gw], g[:gh, :gw], out=m[y : y + gh, xi : xi + gw])
                x += adv
        return m

    def draw(self, frame: np.ndarray, lines: list[str]) -> None:
        m = self.mask(lines, frame.shape[0])
        h, w = m.shape
        box = frame[:h, :w]
        np.right_shift(box, 1, out=box)  # darken the box to half
        box[...] = np.maximum(box, m[:, :, None])


def _fmt(v: float, nd: int = 3) -> str:
    return f"{v:+.{nd}f}" if math.isfinite(v) else "  nan"


# ---------------------------------------------------------------------------
# the encoder
# ---------------------------------------------------------------------------


class _Encoder:
    """x264 through imageio-ffmpeg, to ``<stem>.partial<suffix>``, renamed by :meth:`finish`.

    Frames go to ffmpeg's stdin from a writer thread through a short queue, so
    rendering the next frame overlaps the pipe write (a 640x480 frame is 0.9 MB,
    far more than the pipe buffer) and ffmpeg's encoding in its own process.
    """

    QUEUE = 4  # frames in flight

    def __init__(self, out_path: Path, *, width: int, height: int, fps: float):
        import imageio_ffmpeg

        self.out_path = out_path
        self.tmp = out_path.with_name(out_path.stem + ".partial" + out_path.suffix)
        self._gen = imageio_ffmpeg.write_frames(
            str(self.tmp),
            (width, height),
            fps=fps,
            codec="libx264",
            pix_fmt_out="yuv420p",
            quality=None,
            macro_block_size=2,
            ffmpeg_log_level="error",
            output_params=list(X264_PARAMS),
        )
        self._gen.send(None)
        self._q: queue.Queue = queue.Queue(maxsize=self.QUEUE)
        self._err: BaseException | None = None
        self._thread = threading.Thread(target=self._run, name="umsnn-encode", daemon=True)
        self._thread.start()

    def _run(self) -> None:
        try:
            while (frame := self._q.get()) is not None:
                self._gen.send(frame)
        except BaseException as exc:  # re-raised in the caller's thread
            self._err = exc

    def _put(self, item) -> None:
        while True:
            if self._err is not None:
                raise self._err
            try:
                self._q.put(item, timeout=0.1)
                return
            except queue.Full:
                if not self._thread.is_alive() and self._err is None:
                    raise RuntimeError("video encoder thread stopped") from None

    def write(self, frame: np.ndarray) -> None:
        self._put(np.array(frame, copy=True, order="C"))  # the caller reuses its buffer

    def finish(self) -> None:
        self._put(None)
        self._thread.join()
        if self._err is not None:
            raise self._err
        self._gen.close()
        os.replace(self.tmp, self.out_path)

    def abort(self) -> None:
        while True:  # unblock the thread, drop pending frames
            try:
                self._q.get_nowait()
            except queue.Empty:
                break
        try:
            self._q.put_nowait(None)
        except queue.Full:
            pass
        self._thread.join(timeout=10)
        try:
            self._gen.close()
        except Exception:
            pass
        try:
            self.tmp.unlink()
        except OSError:
            pass


def _check_size(width: int, height: int) -> None:
    for name, v in (("width", width), ("height", height)):
        if not isinstance(v, (int, np.integer)) or v < 16 or v % 2:
            raise ConfigError(f"{name} {v!r}: must be an even integer >= 16 (yuv420p)")


# ---------------------------------------------------------------------------
# entry points
# ---------------------------------------------------------------------------


def _check_speed(speed: float) -> float:
    try:
        v = float(speed)
    except (TypeError, ValueError):
        raise ConfigError(f"speed {speed!r}: must be a positive number (simulated s per video s)") from None
    if not (v > 0) or not math.isfinite(v):
        raise ConfigError(f"speed {speed!r}: must be a positive number (simulated s per video s)")
    return v


def frame_times(
    t_first: float,
    t_last: float,
    *,
    fps: float,
    speed: float = 1.0,
    start: float | None = None,
    end: float | None = None,
) -> np.ndarray:
    """Simulated times of the video's frames: ``a + k * speed / fps`` for k = 0 .. n - 1.

    ``[a, b]`` is the window ``[start, end]`` (default: the first and last ``/state``
    samples, ``t_first`` and ``t_last``) and ``n = frame_count((b - a) / speed, fps)``:
    frame k is shown at video time k / fps.
    """
    speed = _check_speed(speed)
    a = float(t_first if start is None else start)
    b = float(t_last if end is None else end)
    if b < a:
        raise ConfigError(f"render window [{a:g}, {b:g}] s: the end is before the start")
    n = frame_count((b - a) / speed, fps)
    return a + np.arange(n) * (speed / fps)


_STREAMS = {  # what a frame shows: key -> (topic, field, fill non-finite rows forward)
    "q": ("/state", "q", True),
    "q_d": ("/reference", "q_d", True),
    "err": ("/errors", "q_tilde", False),
    "q_raw": ("/state", "q", False),
    "qd_raw": ("/reference", "q_d", False),
    "tau": ("/control", "tau", False),
}


class _Sampler:
    """One logged field sampled at frame times, piece by piece: the last sample at or before."""

    def __init__(self, ffill: bool):
        self.ffill = ffill
        self.t_last: np.ndarray | None = None  # the last row seen (t, value)
        self.v_last: np.ndarray | None = None
        self.finite: np.ndarray | None = None  # the last finite row (ffill)

    def feed(self, t: np.ndarray, v: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """This piece with the previous piece's last row in front (what frames may use)."""
        v = np.asarray(v, dtype=float)
        if self.ffill and len(v):
            if self.finite is not None:
                v = _ffill(np.concatenate([self.finite[None], v]))[1:]
            else:
                v = _ffill(v)
            self.finite = v[-1].copy()
        if self.t_last is not None:
            t = np.concatenate([self.t_last, t])
            v = np.concatenate([self.v_last, v])
        if len(t):
            self.t_last, self.v_last = t[-1:].copy(), v[-1:].copy()
        return t, v


def _frame_values(pieces, t_frames: np.ndarray, have: set[str]):
    """Yield (k, {key: value}) for every frame time, in order, from time-aligned pieces.

    A frame is decided once a sample after its time has been seen (or the data ended),
    so its value is the last sample at or before it, as :func:`sample_indices` picks.
    """
    keys = [k for k, (tp, _, _) in _STREAMS.items() if tp in have]
    if "err" in keys:
        keys = [k for k in keys if k not in ("q_raw", "qd_raw")]
    samplers = {k: _Sampler(_STREAMS[k][2]) for k in keys}
    buffered: dict[str, tuple[np.ndarray, np.ndarray]] = {}
    k = 0
    n = len(t_frames)

    def emit(upto: int):
        out = {}
        for key, (t, v) in buffered.items():
            if len(t):
                out[key] = v[sample_indices(t, t_frames[k:upto])]
        return out

    for piece in pieces:
        last = None
        for key in keys:
            tp, fld, _ = _STREAMS[key]
            rec = piece.get(tp)
            if rec is None or fld not in rec:
                continue
            v = np.asarray(rec[fld], dtype=float)
            if key == "tau":
                v = v.reshape(len(v), -1)[:, 0]
            buffered[key] = samplers[key].feed(np.asarray(rec["t"], dtype=float), v)
            if key == "q" and len(rec["t"]):
                last = float(rec["t"][-1])
        if last is None:
            continue
        upto = int(np.searchsorted(t_frames + _EPS_T, last, side="left"))  # frames before `last`
        if upto > k:
            vals = emit(upto)
            for i in range(upto - k):
                yield k + i, {key: v[i] for key, v in vals.items()}
            k = upto
        if k >= n:
            return
    if k < n and "q" in buffered:
        vals = emit(n)
        for i in range(n - k):
            yield k + i, {key: v[i] for key, v in vals.items()}


def run_label(config: dict) -> str:
    """'<preset>' for the paper's law, '<preset>, law <name>' for any other (a law file's class)."""
    preset, law = str(config.get("preset", "")), str(config.get("law", "adaptive-nn"))
    if law == "adaptive-nn":
        return preset
    return f"{preset}, law {law.rsplit(':', 1)[-1] if ':' in law else law}"


def _overlay_lines(
    plant_name: str, preset: str, t: float, f: dict, q0: np.ndarray, labels: tuple[str, str]
) -> list[str]:
    lines = [f"t = {t:6.2f} s   {preset}"]
    err = f.get("err")
    if err is None and "q_raw" in f and "qd_raw" in f:
        err = f["q_raw"] - f["qd_raw"]
    if err is not None:
        e = err
        travels = get_plant(plant_name).units[1] == "m"  # the passive coordinate is a length: cm
        if travels:
            lines.append(f"err {labels[0]} {_fmt(e[0])} rad  {labels[1]} {_fmt(100 * e[1], 2)} cm")
        else:
            lines.append(f"err {labels[0]} {_fmt(e[0])} rad  {labels[1]} {_fmt(e[1])} rad")
    if get_plant(plant_name).units[1] == "m":
        lines.append(f"{labels[1]} - {labels[1]}0 = {_fmt(100 * (f['q'][1] - q0[1]), 2)} cm")
    if f.get("tau") is not None:
        lines.append(f"tau = {_fmt(float(f['tau']), 2)} N m")
    if f.get("q_d") is not None:
        lines.append("green ghost: reference q_d")
    return lines


@dataclass
class _Plan:
    """What to render: the log's metadata, the frame times and where the samples come from."""

    meta: RunLog  # config, attachments (no samples needed)
    t_frames: np.ndarray
    q0: np.ndarray  # the first /state sample (the cart's start marker)
    have: set  # topics present
    pieces: object  # () -> iterable of time-aligned pieces


_FRAME_TOPICS = ("/state", "/reference", "/errors", "/control")


def _plan_of_log(log: RunLog, fps: float, speed: float = 1.0, start=None, end=None) -> _Plan:
    state = _topic(log, "/state", "q")
    if state is None:
        raise LogError(f"log {log.path}: no /state samples to render")
    t_s, q = state
    t_frames = frame_times(float(t_s[0]), float(t_s[-1]), fps=fps, speed=speed, start=start, end=end)
    have = {tp for tp in _FRAME_TOPICS if _topic(log, tp, "t") is not None}
    return _Plan(meta=log, t_frames=t_frames, q0=_ffill(q[:1])[0], have=have, pieces=lambda: [log.topics])


def render_frames(
    log: RunLog,
    *,
    fps: float = 30,
    width: int = 640,
    height: int = 480,
    camera: str | None = None,
    fast: bool = True,
    ghost: bool = True,
    overlay: bool = True,
    speed: float = 1.0,
    start: float | None = None,
    end: float | None = None,
):
    """Yield the video's frames, (height, width, 3) uint8, one per frame time (no encoding).

    Frame count and times as in :func:`render_log`. The same array is reused for
    every frame: copy it to keep it.
    """
    _check_size(width, height)
    yield from _render_plan(
        _plan_of_log(log, fps, speed, start, end),
        width=width,
        height=height,
        camera=camera,
        fast=fast,
        ghost=ghost,
        overlay=overlay,
    )


def _render_plan(plan: _Plan, *, width: int, height: int, camera, fast: bool, ghost: bool, overlay: bool):
    scene = LogScene(plan.meta, width=width, height=height, camera=camera, fast=fast, ghost=ghost)
    try:
        scene.set_start(plan.q0)
        ov = _Overlay(width, height) if overlay else None
        preset = run_label(plan.meta.config)
        frame = np.empty((height, width, 3), np.uint8)
        for k, f in _frame_values(plan.pieces(), plan.t_frames, plan.have):
            scene.render(f["q"], f.get("q_d"), out=frame)
            if ov is not None:
                ov.draw(
                    frame,
                    _overlay_lines(scene.plant.name, preset, float(plan.t_frames[k]), f, plan.q0, scene.plant.labels),
                )
            yield frame
    finally:
        scene.close()


def _encode(
    plan: _Plan,
    out_path,
    *,
    fps: float,
    width: int,
    height: int,
    camera,
    fast: bool,
    progress: bool,
    ghost: bool,
    overlay: bool,
    t_start: float,
) -> dict:
    out_path = Path(out_path)
    n = len(plan.t_frames)
    gen = _render_plan(plan, width=width, height=height, camera=camera, fast=fast, ghost=ghost, overlay=overlay)
    enc = None
    t_render = t_encode = 0.0
    frames = 0
    try:
        from umsnn_mj.progress import bar as tqdm

        t0 = time.perf_counter()
        frame = next(gen)  # model, GL context, first frame: errors surface before the bar
        t_setup = time.perf_counter() - t0
        t_first = time.perf_counter() - t_start
        enc = _Encoder(out_path, width=width, height=height, fps=fps)
        with tqdm(total=n, unit="frame", desc=f"render {out_path.name}", disable=not progress, leave=False) as bar:
            while frame is not None:
                t1 = time.perf_counter()
                enc.write(frame)
                t_encode += time.perf_counter() - t1
                frames += 1
                bar.update(1)
                t0 = time.perf_counter()
                frame = next(gen, None)
                t_render += time.perf_counter() - t0
        t1 = time.perf_counter()
        enc.finish()
        t_encode += time.perf_counter() - t1
    except BaseException:
        gen.close()
        if enc is not None:
            enc.abort()
        raise
    seconds = time.perf_counter() - t_start
    return {
        "path": str(out_path),
        "frames": frames,
        "seconds": seconds,
        "setup_seconds": t_setup,
        "first_frame_seconds": t_first,
        "render_fps": (frames - 1) / t_render if t_render > 0 else float("inf"),
        "encode_fps": frames / t_encode if t_encode > 0 else float("inf"),
        "fps": frames / seconds if seconds > 0 else float("inf"),
        "width": width,
        "height": height,
        "camera": (camera or DEFAULT_CAMERAS.get(plan.meta.plant, "")),
        "fast": fast,
        "t_first": float(plan.t_frames[0]),
        "t_last": float(plan.t_frames[-1]),
    }


def _check_out(out_path) -> Path:
    out_path = Path(out_path)
    if out_path.suffix.lower() != ".mp4":
        raise ConfigError(f"video path {str(out_path)!r}: must end in .mp4")
    return out_path


def render_log(
    log: RunLog,
    out_path,
    *,
    fps: float = 30,
    width: int = 640,
    height: int = 480,
    camera: str | None = None,
    fast: bool = True,
    progress: bool = True,
    ghost: bool = True,
    overlay: bool = True,
    speed: float = 1.0,
    start: float | None = None,
    end: float | None = None,
) -> dict:
    """Render ``log`` to an mp4 at ``out_path``; return timing figures.

    The video has ``floor((end - start) / speed * fps) + 1`` frames, frame k at
    simulated time ``start + k * speed / fps`` (:func:`frame_times`; ``speed``
    simulated seconds per video second); ``start`` and ``end`` default to the first
    and last ``/state`` samples. Each frame shows the last sample logged at or
    before its time. ``camera`` defaults to ``"top"`` for the arm and ``"follow"``
    (tracks the cart) for the cart. ``width`` and ``height`` must be even (yuv420p).

    Returns ``{"path", "frames", "seconds", "setup_seconds", "first_frame_seconds",
    "render_fps", "encode_fps", "fps", "width", "height", "camera", "fast",
    "t_first", "t_last"}``: ``seconds`` is the wall time of the whole call,
    ``first_frame_seconds`` from the call to the first frame rendered, ``fps``
    frames per wall second end to end (setup included), ``setup_seconds`` loading
    the model, making the GL context and the first frame, ``render_fps`` frames
    per second of rendering alone after that (scene, GL, overlay), ``encode_fps``
    frames per second of the time the caller waited on the encoder (queueing
    frames, finishing the file); ffmpeg encodes in its own process in parallel with
    rendering, so this is high unless encoding is the bottleneck.
    :func:`bench_render` measures the encoder's own throughput.
    """
    t_start = time.perf_counter()
    out_path = _check_out(out_path)
    _check_size(width, height)
    plan = _plan_of_log(log, fps, speed, start, end)
    out_path.parent.mkdir(parents=True, exist_ok=True)
    return _encode(
        plan,
        out_path,
        fps=fps,
        width=width,
        height=height,
        camera=camera,
        fast=fast,
        progress=progress,
        ghost=ghost,
        overlay=overlay,
        t_start=t_start,
    )


def render_file(
    log_path,
    out_path,
    *,
    fps: float = 30,
    width: int = 640,
    height: int = 480,
    camera: str | None = None,
    fast: bool = True,
    progress: bool = True,
    ghost: bool = True,
    overlay: bool = True,
    speed: float = 1.0,
    start: float | None = None,
    end: float | None = None,
) -> dict:
    """:func:`render_log` of the log at ``log_path``, streamed from the file.

    Only the frames' window is read (through the log's chunk index), one piece at
    a time (:meth:`umsnn_mj.log.LogFile.iter_chunks`), so memory does not grow with
    the log's length; the frames are those :func:`render_log` draws from the whole log.
    """
    from umsnn_mj.log.reader import open_log

    t_start = time.perf_counter()
    out_path = _check_out(out_path)
    _check_size(width, height)
    speed = _check_speed(speed)
    with open_log(log_path) as lf:
        plan = _plan_of_file(lf, fps=fps, speed=speed, start=start, end=end)
        out_path.parent.mkdir(parents=True, exist_ok=True)
        return _encode(
            plan,
            out_path,
            fps=fps,
            width=width,
            height=height,
            camera=camera,
            fast=fast,
            progress=progress,
            ghost=ghost,
            overlay=overlay,
            t_start=t_start,
        )


def _plan_of_file(lf, *, fps: float, speed: float = 1.0, start=None, end=None) -> _Plan:
    """The plan of a video of an open :class:`~umsnn_mj.log.LogFile`, its samples streamed."""
    meta = RunLog(
        path=lf.path,
        topics={},
        config=lf.config,
        status=lf.status,
        attachments=dict(lf.attachments),
        complete=lf.complete,
    )
    have = set(lf.topic_names()) & set(_FRAME_TOPICS)
    span = lf.time_range()
    first = lf.read(["/state"], end=span[0]) if span and "/state" in have else None
    if first is None or not len(first["/state"]["t"]):
        raise LogError(f"log {lf.path}: no /state samples to render")
    t0, q0 = float(first["/state"]["t"][0]), _ffill(first["/state"]["q"][:1])[0]
    t_frames = frame_times(t0, span[1], fps=fps, speed=speed, start=start, end=end)
    if start is not None or end is not None:  # an empty window: one line, before any output
        next(iter(lf.iter_chunks(["/state"], start=start, end=end)))
    lead = max(1.0, 2 * speed / fps)  # s read before the first frame: its sample is at or before it
    topics = [tp for tp in _FRAME_TOPICS if tp in have]

    def pieces():
        return lf.iter_chunks(topics, start=float(t_frames[0]) - lead, end=float(t_frames[-1]))

    return _Plan(meta=meta, t_frames=t_frames, q0=q0, have=have, pieces=pieces)


def format_render_stats(stats: dict) -> str:
    """One line for the CLI: frames, wall time and the three rates."""
    return (
        f"{stats['path']}: {stats['frames']} frames {stats['width']}x{stats['height']} "
        f"in {stats['seconds']:.2f} s ({stats['fps']:.0f} fps end to end; render "
        f"{stats['render_fps']:.0f} fps, encode {stats['encode_fps']:.0f} fps)"
    )


# ---------------------------------------------------------------------------
# a synthetic log (tests, benchmarks) and the benchmark
# ---------------------------------------------------------------------------


def synthetic_log(
    plant: str = "manipulator",
    *,
    duration: float = 2.0,
    dt: float = 0.01,
    offset=None,
    decay: float = 1.0,
    preset: str = "synthetic",
    ghost_equals_plant: bool = False,
) -> RunLog:
    """A RunLog with made-up but plausible arrays on every topic, nothing simulated.

    q = q_d + offset * exp(-t / decay): a large initial tracking error (default
    [1.48, -0.6] rad for the arm, the paper's initial q1 error; [0.6 rad, 3 cm]
    for the cart) that decays. ``ghost_equals_plant`` sets q_d = q (no error).
    """
    t = np.arange(int(round(duration / dt)) + 1) * dt
    motions = {  # plant -> (q_d(t), the default initial error)
        "manipulator": (
            lambda: np.stack([0.5 * np.pi * (1 + np.sin(0.1 * t)), 0.4 * np.sin(1.5 * t)], axis=1),
            [1.48, -0.6],
        ),
        "vibro-cart": (
            lambda: np.stack([np.pi / 3 * np.cos(2 * np.pi * t / 1.1), 0.07 * t / 6.6], axis=1),
            [0.6, -0.03],
        ),
    }
    if plant not in motions:
        raise ConfigError(f"unknown plant {plant!r}: allowed {', '.join(motions)}")
    make, default_off = motions[plant]
    q_d = make()
    off = np.array(default_off if offset is None else offset, float)
    n_alpha = get_plant(plant).n_alpha
    q = q_d + off[None, :] * np.exp(-t / decay)[:, None]
    if ghost_equals_plant:
        q_d = q.copy()
    qdot = np.gradient(q, dt, axis=0)
    qdot_d = np.gradient(q_d, dt, axis=0)
    qddot_d = np.gradient(qdot_d, dt, axis=0)
    q_tilde = q - q_d
    tau = 20 * np.sin(2 * t) + 15 * np.exp(-t)
    chi = np.sin(1.3 * t) + 0.3 * np.cos(3 * t)
    chi_hat = chi * (1 - np.exp(-2 * t)) + 0.05 * np.sin(7 * t)
    z = np.zeros_like(t)
    topics = {
        "/state": {"t": t, "q": q, "qdot": qdot},
        "/reference": {"t": t, "q_d": q_d, "qdot_d": qdot_d, "qddot_d": qddot_d},
        "/errors": {"t": t, "q_tilde": q_tilde, "qdot_tilde": qdot - qdot_d, "delta": (qdot - qdot_d) + 5 * q_tilde},
        "/control": {"t": t, "tau": tau, "tau_c": 0.8 * tau, "tau_n": 0.2 * tau, "xi": z, "tau_applied": tau},
        "/adaptation": {"t": t, "alpha_hat": np.zeros((len(t), n_alpha)), "w_hat_norm": z, "eta": z, "kappa": z},
        "/nn": {"t": t, "chi": chi, "chi_hat": chi_hat},
        "/disturbance": {
            "t": t,
            "matched": 0.2 * np.sin(t),
            "mismatched": 0.2 * np.sin(t),
            "push": np.zeros((len(t), 2)),
        },
    }
    return RunLog(
        path=f"<synthetic {plant}>", topics=topics, config={"plant": plant, "preset": preset, "duration": duration}
    )


def bench_render(
    *,
    sizes=((320, 240), (640, 480), (1280, 720)),
    fast=(True, False),
    plant: str = "manipulator",
    seconds: float = 6.0,
    fps: float = 30,
    out_dir=None,
    echo: bool = True,
) -> list[dict]:
    """Measure frames per second for rendering alone, encoding alone and both end to end.

    For each size and visual setting: render ``floor(seconds * fps) + 1`` frames of a
    synthetic log (render fps: scene, GL and overlay, no encoder), x264-encode the
    same number of pre-rendered frames (encode fps), and run :func:`render_log`
    (end-to-end fps, where ffmpeg encodes in parallel with rendering). Prints a table
    when ``echo``; returns its rows.
    """
    import tempfile

    log = synthetic_log(plant, duration=seconds)
    rows = []
    with tempfile.TemporaryDirectory() as tmp:
        tmp = Path(out_dir or tmp)
        for w, h in sizes:
            for f in fast:
                frames = []
                for fr in render_frames(log, fps=fps, width=w, height=h, fast=f):
                    if not frames:  # setup and first frame not timed
                        t0 = time.perf_counter()
                    if len(frames) < 30:
                        frames.append(fr.copy())
                n = frame_count(seconds, fps)
                t_r = (time.perf_counter() - t0) * n / (n - 1)
                path = tmp / f"bench_{w}x{h}_{'fast' if f else 'full'}.mp4"
                t0 = time.perf_counter()
                enc = _Encoder(path, width=w, height=h, fps=fps)
                for k in range(n):
                    enc.write(frames[k % len(frames)])
                enc.finish()
                t_e = time.perf_counter() - t0
                stats = render_log(log, path, fps=fps, width=w, height=h, fast=f, progress=False)
                rows.append(
                    {
                        "width": w,
                        "height": h,
                        "fast": f,
                        "frames": n,
                        "render_fps": n / t_r,
                        "encode_fps": n / t_e,
                        "end_to_end_fps": stats["fps"],
                        "steady_fps": (stats["frames"] - 1) / max(stats["seconds"] - stats["setup_seconds"], 1e-9),
                        "setup_seconds": stats["setup_seconds"],
                        "ms_per_frame_render": 1e3 * t_r / n,
                    }
                )
    if echo:
        print(format_bench(rows))
    return rows


def format_bench(rows: list[dict]) -> str:
    """The rows of :func:`bench_render` as a text table (end to end: with / without setup)."""
    head = (
        f"{'size':>10} {'visuals':>7} {'render fps':>10} {'ms/frame':>8} {'encode fps':>10} "
        f"{'end-to-end fps':>14} {'steady fps':>10} {'setup s':>7}"
    )
    out = [head]
    for r in rows:
        out.append(
            f"{r['width']:>4}x{r['height']:<5} {'fast' if r['fast'] else 'full':>7} "
            f"{r['render_fps']:>10.0f} {r['ms_per_frame_render']:>8.2f} "
            f"{r['encode_fps']:>10.0f} {r['end_to_end_fps']:>14.0f} "
            f"{r['steady_fps']:>10.0f} {r['setup_seconds']:>7.2f}"
        )
    return "\n".join(out)
