"""The 3D scene of a run, for Foxglove: the plant's frames, its geometry and the reference ghost.

Three channels, all in Foxglove's own protobuf schemas (from ``foxglove-sdk``:
``foxglove.messages.<Type>.get_schema()`` and ``.encode()``; nothing written by hand):

* ``/tf`` (``foxglove.FrameTransforms``), at the frame rate (default 60 Hz): one
  transform per body of the model, parent body -> body (the world body is the root
  frame ``world``), and the same for the reference ghost, ``ref/<body>``, posed at
  q_d. Every moving body's frame is in every message.
* ``/scene`` (``foxglove.SceneUpdate``), once: one entity per body, frame-locked
  to that body's frame, lifetime 0 (forever), holding the body's visible geoms
  (MuJoCo groups 0-2) as Foxglove primitives: box -> cube, sphere and ellipsoid
  -> sphere, cylinder -> cylinder, capsule -> cylinder + two spheres, plane -> a
  1 mm thick cube whose top face is the plane (a size of 0 becomes
  ``10 * model.stat.extent``). Colour as MuJoCo draws it: the material's rgba
  unless the geom's own rgba is set; a textured material takes its texture's mean
  colour. Meshes, height fields and SDFs are skipped (no geom of our plants has one).
* ``/scene/reference`` (``foxglove.SceneUpdate``), once: the translucent green
  ghost of every moving body, on the ``ref/`` frames, radii (box: half sizes)
  scaled by :data:`umsnn_mj.viz.video.GHOST_SCALE` like the video's ghost, so it
  hides inside the plant where the plant is on its reference.

Frame timing is the video's (:func:`umsnn_mj.viz.video.sample_indices`): frame k is
at ``t0 + k / rate_hz`` (t0: the first sample) and shows the last logged sample at
or before it. A transform message is stamped (``log_time`` and the transforms'
``timestamp``) with the time of the sample it shows, so at any time the 3D panel
and the plots of ``/state`` agree exactly; when the log is sparser than the frame
rate, frames that would repeat a sample are dropped. Non-finite rows (a diverging
run) show the last finite row, as in the video.

:class:`SceneStream` works chunk by chunk (state carried across chunks: the next
frame, the last sample); any split of the same samples gives the same messages,
byte for byte. Poses come from ``mj_kinematics`` on the stream's own ``MjData``
(qpos = ``qpos0`` with q put at :meth:`Plant.addresses`), like the video renderer.
"""

from __future__ import annotations

import math

import mujoco
import numpy as np

from umsnn_mj.errors import ConfigError
from umsnn_mj.viz.video import GHOST_RGBA, GHOST_SCALE, sample_indices

TF_TOPIC = "/tf"
SCENE_TOPIC = "/scene"
REFERENCE_SCENE_TOPIC = "/scene/reference"
SCENE_TOPICS = (TF_TOPIC, SCENE_TOPIC, REFERENCE_SCENE_TOPIC)

WORLD_FRAME = "world"
REF_PREFIX = "ref/"
DEFAULT_RATE_HZ = 60.0
PLANE_THICKNESS = 1e-3  # m: a plane is drawn as a cube this thick, its top face at the plane
VISIBLE_GROUPS = 3  # MuJoCo draws geom groups 0, 1, 2 by default

_ENCODING = "protobuf"
_SNAP = 1e-12  # |value| below this in a relative pose is round-off of an exact 0 (m, unit quaternion)
_EPS_FRAMES = 1e-6  # frames: the video's frame_count tolerance (a float short of k/rate counts)

_G = mujoco.mjtGeom
_PLANE, _SPHERE, _CAPSULE, _ELLIPSOID, _CYLINDER, _BOX = (
    int(_G.mjGEOM_PLANE),
    int(_G.mjGEOM_SPHERE),
    int(_G.mjGEOM_CAPSULE),
    int(_G.mjGEOM_ELLIPSOID),
    int(_G.mjGEOM_CYLINDER),
    int(_G.mjGEOM_BOX),
)
_DRAWN = {_PLANE, _SPHERE, _CAPSULE, _ELLIPSOID, _CYLINDER, _BOX}  # meshes, hfields, SDFs: not
_DEFAULT_GEOM_RGBA = (0.5, 0.5, 0.5, 1.0)  # MuJoCo's "not set": the material's colour shows
_TEXROLE_RGB = 1  # mjtTextureRole mjTEXROLE_RGB


def _fg():
    """foxglove.messages, imported on first use (the scene is optional for a run)."""
    import foxglove.messages as fm

    return fm


# ---------------------------------------------------------------------------
# frame timing (shared with the live stream)
# ---------------------------------------------------------------------------


class FrameClock:
    """Frame times ``t0 + k / rate_hz`` over sample times that arrive in chunks.

    :meth:`select` takes the sample times of one chunk (increasing, after every
    earlier chunk's) and returns, for every frame that falls in it, the index of the
    last sample at or before the frame time; index -1 is the previous chunk's last
    sample. A sample is chosen at most once (later frames that would show it again
    are dropped), so the result is increasing. Any split gives the same choice.
    """

    def __init__(self, rate_hz: float):
        if not (isinstance(rate_hz, (int, float)) and math.isfinite(rate_hz) and rate_hz > 0):
            raise ConfigError(f"frame rate {rate_hz!r}: must be a positive number of Hz")
        self.rate_hz = float(rate_hz)
        self.t0: float | None = None
        self._k = 0  # next frame
        self._t_prev: float | None = None  # last sample time of the previous chunk
        self._last_chosen: float | None = None

    def select(self, t: np.ndarray) -> np.ndarray:
        t = np.asarray(t, dtype=np.float64)
        if t.size == 0:
            return np.empty(0, dtype=np.int64)
        if self.t0 is None:
            self.t0 = float(t[0])
        k_end = int(math.floor((float(t[-1]) - self.t0) * self.rate_hz + _EPS_FRAMES)) + 1
        out = np.empty(0, dtype=np.int64)
        if k_end > self._k:
            t_frames = self.t0 + np.arange(self._k, k_end) / self.rate_hz
            if self._t_prev is None:
                ext = t
            else:
                ext = np.concatenate([[self._t_prev], t])
            idx = sample_indices(ext, t_frames) - (0 if self._t_prev is None else 1)
            idx = np.unique(idx)  # sorted; one frame per sample
            if self._last_chosen is not None and idx.size and idx[0] == -1 and self._t_prev == self._last_chosen:
                idx = idx[1:]
            out = idx
            self._k = k_end
        if out.size:
            self._last_chosen = float(t[out[-1]]) if out[-1] >= 0 else self._t_prev
        self._t_prev = float(t[-1])
        return out


def _ffill_rows(a: np.ndarray, last: np.ndarray | None) -> tuple[np.ndarray, np.ndarray | None]:
    """Rows with a non-finite entry take the last finite row (``last`` from earlier chunks;
    zeros before the first); returns the filled rows and the new last finite row."""
    a = np.asarray(a, dtype=np.float64)
    ok = np.all(np.isfinite(a), axis=1)
    if ok.all():
        return a, (a[-1].copy() if len(a) else last)
    src = np.where(ok, np.arange(len(a)), -1)
    src = np.maximum.accumulate(src)
    fill = np.zeros(a.shape[1]) if last is None else last
    out = np.where((src >= 0)[:, None], a[np.maximum(src, 0)], fill[None, :])
    return out, (out[-1].copy() if len(out) else last)


# ---------------------------------------------------------------------------
# geometry
# ---------------------------------------------------------------------------


def _quat_mul(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Hamilton product of MuJoCo quaternions (w, x, y, z) along the last axis."""
    w1, x1, y1, z1 = np.moveaxis(np.asarray(a, dtype=np.float64), -1, 0)
    w2, x2, y2, z2 = np.moveaxis(np.asarray(b, dtype=np.float64), -1, 0)
    return np.stack(
        [
            w1 * w2 - x1 * x2 - y1 * y2 - z1 * z2,
            w1 * x2 + x1 * w2 + y1 * z2 - z1 * y2,
            w1 * y2 - x1 * z2 + y1 * w2 + z1 * x2,
            w1 * z2 + x1 * y2 - y1 * x2 + z1 * w2,
        ],
        axis=-1,
    )


def _rotate(q: np.ndarray, v: np.ndarray) -> np.ndarray:
    """Vector(s) ``v`` (..., 3) rotated by unit quaternion(s) ``q`` (..., 4), (w, x, y, z)."""
    q = np.asarray(q, dtype=np.float64)
    v = np.asarray(v, dtype=np.float64)
    w = q[..., :1]
    u = q[..., 1:]
    c = 2.0 * np.cross(u, v)
    return v + w * c + np.cross(u, c)


def _pose(pos, quat):
    fm = _fg()
    return fm.Pose(
        position=fm.Vector3(x=float(pos[0]), y=float(pos[1]), z=float(pos[2])),
        orientation=fm.Quaternion(x=float(quat[1]), y=float(quat[2]), z=float(quat[3]), w=float(quat[0])),
    )


def geom_rgba(model, g: int) -> tuple[float, float, float, float]:
    """The colour MuJoCo draws geom ``g`` with: its rgba if set, else its material's
    (times the mean colour of the material's texture, if any), else its rgba."""
    own = tuple(float(v) for v in model.geom_rgba[g])
    mat = int(model.geom_matid[g])
    if mat < 0 or not np.allclose(own, _DEFAULT_GEOM_RGBA):
        return own
    rgba = np.array(model.mat_rgba[mat], dtype=np.float64)
    texid = np.asarray(model.mat_texid[mat]).reshape(-1)
    tex = int(texid[_TEXROLE_RGB]) if texid.size > _TEXROLE_RGB else int(texid[0])
    if tex >= 0:
        n = int(model.tex_nchannel[tex])
        adr = int(model.tex_adr[tex])
        size = int(model.tex_width[tex]) * int(model.tex_height[tex]) * n
        pix = np.asarray(model.tex_data[adr : adr + size], dtype=np.float64).reshape(-1, n)
        rgba[:3] *= pix[:, :3].mean(axis=0) / 255.0 if n >= 3 else pix[:, 0].mean() / 255.0
    return tuple(float(v) for v in rgba)


def geom_primitives(model, g: int, *, scale: float = 1.0, rgba=None) -> dict[str, list]:
    """Foxglove primitives of geom ``g`` in its body's frame: ``{"cubes": [...], ...}``.

    ``scale`` multiplies radii (box, plane: half sizes; cylinder and ellipsoid: every
    size) but not a capsule's length, as the video scales its ghost. Empty for
    meshes, height fields and SDFs.
    """
    fm = _fg()
    gtype = int(model.geom_type[g])
    size = np.array(model.geom_size[g], dtype=np.float64)
    pos = np.array(model.geom_pos[g], dtype=np.float64)
    quat = np.array(model.geom_quat[g], dtype=np.float64)
    c = geom_rgba(model, g) if rgba is None else tuple(rgba)
    color = fm.Color(r=c[0], g=c[1], b=c[2], a=c[3])
    out: dict[str, list] = {"cubes": [], "spheres": [], "cylinders": []}

    def vec(v):
        return fm.Vector3(x=float(v[0]), y=float(v[1]), z=float(v[2]))

    if gtype == _BOX:
        out["cubes"].append(fm.CubePrimitive(pose=_pose(pos, quat), size=vec(2 * scale * size), color=color))
    elif gtype == _PLANE:
        extent = 10.0 * float(model.stat.extent)
        half = [s if s > 0 else extent for s in size[:2]]
        centre = pos + _rotate(quat, np.array([0.0, 0.0, -PLANE_THICKNESS / 2]))
        out["cubes"].append(
            fm.CubePrimitive(
                pose=_pose(centre, quat),
                size=vec([2 * scale * half[0], 2 * scale * half[1], PLANE_THICKNESS]),
                color=color,
            )
        )
    elif gtype == _SPHERE:
        d = 2 * scale * size[0]
        out["spheres"].append(fm.SpherePrimitive(pose=_pose(pos, quat), size=vec([d, d, d]), color=color))
    elif gtype == _ELLIPSOID:
        out["spheres"].append(fm.SpherePrimitive(pose=_pose(pos, quat), size=vec(2 * scale * size), color=color))
    elif gtype == _CYLINDER:
        d, h = 2 * scale * size[0], 2 * scale * size[1]
        out["cylinders"].append(
            fm.CylinderPrimitive(
                pose=_pose(pos, quat), size=vec([d, d, h]), bottom_scale=1.0, top_scale=1.0, color=color
            )
        )
    elif gtype == _CAPSULE:
        d, half = 2 * scale * size[0], size[1]  # the length is not scaled: caps stay inside
        out["cylinders"].append(
            fm.CylinderPrimitive(
                pose=_pose(pos, quat), size=vec([d, d, 2 * half]), bottom_scale=1.0, top_scale=1.0, color=color
            )
        )
        for sign in (-1.0, 1.0):
            cap = pos + _rotate(quat, np.array([0.0, 0.0, sign * half]))
            out["spheres"].append(fm.SpherePrimitive(pose=_pose(cap, quat), size=vec([d, d, d]), color=color))
    return out


def _visible(model, g: int) -> bool:
    return (
        int(model.geom_group[g]) < VISIBLE_GROUPS
        and float(model.geom_rgba[g][3]) > 0
        and int(model.geom_type[g]) in _DRAWN
    )


# ---------------------------------------------------------------------------
# the stream
# ---------------------------------------------------------------------------


class SceneStream:
    """The scene channels of one run: :meth:`channels`, :meth:`initial`, :meth:`on_chunk`.

    ``model`` is the compiled MjModel the run uses (its geometry is drawn);
    ``plant_name`` names the plant whose :meth:`Plant.addresses` map q to qpos.
    ``rate_hz`` is the frame rate of ``/tf``; ``ghost=False`` leaves out the
    reference ghost (its frames and ``/scene/reference``).

    Messages are returned as ``(topic, log_time_ns, payloads)``: ``log_time_ns`` a
    uint64 array (simulated ns, ``rint(t * 1e9)`` as the log writer does), one
    ``bytes`` payload per entry.
    """

    def __init__(self, model, plant_name: str, *, rate_hz: float = DEFAULT_RATE_HZ, ghost: bool = True):
        from umsnn_mj.plants import get_plant

        self._mj = mujoco
        self.model = model
        self.plant = get_plant(plant_name)
        self.qadr, _ = self.plant.addresses(model)
        self.ghost = bool(ghost)
        self.clock = FrameClock(rate_hz)
        self.data = mujoco.MjData(model)
        self._last_q: np.ndarray | None = None  # last finite rows, across chunks
        self._last_qd: np.ndarray | None = None
        self._prev: tuple[np.ndarray, np.ndarray] | None = None  # last sample (q, q_d), filled
        self._prev_t = 0.0
        nb = model.nbody
        self.body_frames = [WORLD_FRAME] + [model.body(b).name or f"body{b}" for b in range(1, nb)]
        self.moving = [b for b in range(1, nb) if int(model.body_weldid[b]) != 0]
        self.parents = [int(model.body_parentid[b]) for b in range(nb)]
        self.ref_frames = [
            self.body_frames[b] if (b == 0 or b not in self.moving) else REF_PREFIX + self.body_frames[b]
            for b in range(nb)
        ]

    @property
    def rate_hz(self) -> float:
        return self.clock.rate_hz

    # --- channels and the one-off scene ------------------------------------------------

    def channels(self) -> list[tuple[str, str, str, bytes]]:
        """(topic, schema_name, schema_encoding, schema_data) of every scene channel;
        messages are ``protobuf`` encoded."""
        fm = _fg()
        types = {TF_TOPIC: fm.FrameTransforms, SCENE_TOPIC: fm.SceneUpdate, REFERENCE_SCENE_TOPIC: fm.SceneUpdate}
        out = []
        for topic in self.topics():
            s = types[topic].get_schema()
            out.append((topic, s.name, s.encoding, bytes(s.data)))
        return out

    def topics(self) -> tuple[str, ...]:
        return SCENE_TOPICS if self.ghost else (TF_TOPIC, SCENE_TOPIC)

    def _entities(self, bodies, frames, prefix, scale, rgba, t0):
        fm = _fg()
        stamp = _timestamp(_ns(t0))
        out = []
        for b in bodies:
            prims: dict[str, list] = {"cubes": [], "spheres": [], "cylinders": []}
            names = []
            for g in range(self.model.ngeom):
                if int(self.model.geom_bodyid[g]) != b or not _visible(self.model, g):
                    continue
                names.append(self.model.geom(g).name or f"geom{g}")
                for kind, items in geom_primitives(self.model, g, scale=scale, rgba=rgba).items():
                    prims[kind].extend(items)
            if not names:
                continue
            meta = [
                fm.KeyValuePair(key="body", value=self.body_frames[b]),
                fm.KeyValuePair(key="geoms", value=",".join(names)),
            ]
            out.append(
                fm.SceneEntity(
                    timestamp=stamp,
                    frame_id=frames[b],
                    id=prefix + self.body_frames[b],
                    frame_locked=True,
                    metadata=meta,
                    **prims,
                )
            )
        return out

    def scene_update(self, *, reference: bool = False, t0: float = 0.0) -> bytes:
        """The encoded ``SceneUpdate`` of the plant (every body, the world's geoms
        included) or, with ``reference``, of the ghost (moving bodies)."""
        fm = _fg()
        if reference:
            ents = self._entities(self.moving, self.ref_frames, REF_PREFIX, GHOST_SCALE, GHOST_RGBA, t0)
        else:
            ents = self._entities(range(self.model.nbody), self.body_frames, "plant/", 1.0, None, t0)
        return fm.SceneUpdate(entities=ents).encode()

    def initial(self, t0: float = 0.0) -> list[tuple[str, np.ndarray, list[bytes]]]:
        """The one-off scene messages (``/scene``, ``/scene/reference``), at ``t0``."""
        lt = np.array([_ns(t0)], dtype=np.uint64)
        out = [(SCENE_TOPIC, lt, [self.scene_update(t0=t0)])]
        if self.ghost:
            out.append((REFERENCE_SCENE_TOPIC, lt.copy(), [self.scene_update(reference=True, t0=t0)]))
        return out

    # --- transforms, chunk by chunk --------------------------------------------------

    def on_chunk(self, t, q, q_d=None) -> list[tuple[str, np.ndarray, list[bytes]]]:
        """``/tf`` messages for the frames that fall in this chunk of logged samples.

        ``t`` (N,) simulated s, ``q`` (N, 2) measured [q_c, q_n], ``q_d`` (N, 2) the
        reference (None: the ghost keeps its last pose, or q = 0 before any).
        """
        t = np.asarray(t, dtype=np.float64).reshape(-1)
        if len(t) == 0:
            return []
        q = np.asarray(q, dtype=np.float64).reshape(len(t), -1)
        q_d = np.full_like(q, np.nan) if q_d is None else np.asarray(q_d, dtype=np.float64).reshape(len(t), -1)
        q, self._last_q = _ffill_rows(q, self._last_q)
        q_d, self._last_qd = _ffill_rows(q_d, self._last_qd)
        idx = self.clock.select(t)
        if idx.size:
            if self._prev is not None:  # index -1: the previous chunk's last sample
                t_ext = np.concatenate([[self._prev_t], t])
                q_ext = np.concatenate([self._prev[0][None], q])
                qd_ext = np.concatenate([self._prev[1][None], q_d])
                sel = idx + 1
            else:
                t_ext, q_ext, qd_ext, sel = t, q, q_d, idx
            ns = np.rint(t_ext[sel] * 1e9).astype(np.uint64)
            payloads = self.transforms(q_ext[sel], qd_ext[sel] if self.ghost else None, ns)
        self._prev = (q[-1].copy(), q_d[-1].copy())
        self._prev_t = float(t[-1])
        if not idx.size:
            return []
        return [(TF_TOPIC, ns, payloads)]

    def poses(self, q) -> tuple[np.ndarray, np.ndarray]:
        """World poses of every body at each row of ``q`` (F, 2): xpos (F, nbody, 3),
        xquat (F, nbody, 4), from ``mj_kinematics``."""
        q = np.asarray(q, dtype=np.float64).reshape(-1, len(self.qadr))
        d, m = self.data, self.model
        xpos = np.empty((len(q), m.nbody, 3))
        xquat = np.empty((len(q), m.nbody, 4))
        for k in range(len(q)):
            d.qpos[:] = m.qpos0
            d.qpos[self.qadr] = q[k]
            self._mj.mj_kinematics(m, d)
            xpos[k] = d.xpos
            xquat[k] = d.xquat
        return xpos, xquat

    def _relative(self, q, bodies) -> tuple[np.ndarray, np.ndarray]:
        """Pose of each of ``bodies`` in its parent's frame, per row of ``q``:
        translation (F, B, 3), quaternion (F, B, 4) in MuJoCo's (w, x, y, z)."""
        xpos, xquat = self.poses(q)
        b = np.asarray(list(bodies), dtype=np.int64)
        p = np.asarray([self.parents[i] for i in b], dtype=np.int64)
        conj = xquat[:, p] * np.array([1.0, -1.0, -1.0, -1.0])
        pos = _rotate(conj, xpos[:, b] - xpos[:, p])
        quat = _quat_mul(conj, xquat[:, b])
        # round-off of the difference (e.g. 2e-16 m for an exact 0) would cost bytes
        # in every message: snap it to the exact zero protobuf does not send
        pos[np.abs(pos) < _SNAP] = 0.0
        quat[np.abs(quat) < _SNAP] = 0.0
        return pos, quat

    def transforms(self, q, q_d, log_time_ns) -> list[bytes]:
        """Encoded ``FrameTransforms``, one per row of ``q`` (F, 2): parent -> body for
        every body and, unless ``q_d`` is None, ``ref/`` frames of the moving bodies at
        ``q_d``; each stamped with its entry of ``log_time_ns`` (F,)."""
        fm = _fg()
        bodies = list(range(1, self.model.nbody))
        sets = [(self.body_frames, bodies, *self._relative(q, bodies))]
        if q_d is not None and self.moving:
            sets.append((self.ref_frames, self.moving, *self._relative(q_d, self.moving)))
        rows = []  # per set: per body, (parent frame, child frame)
        for frames, bodies, _, _ in sets:
            rows.append([(frames[self.parents[b]], frames[b]) for b in bodies])
        out = []
        for k, ns in enumerate(np.asarray(log_time_ns, dtype=np.uint64).tolist()):
            stamp = _timestamp(ns)
            tfs = []
            for (_frames, _bodies, pos, quat), names in zip(sets, rows):
                pk, qk = pos[k].tolist(), quat[k].tolist()
                for j, (parent, child) in enumerate(names):
                    x, y, z = pk[j]
                    w, qx, qy, qz = qk[j]
                    tfs.append(
                        fm.FrameTransform(
                            timestamp=stamp,
                            parent_frame_id=parent,
                            child_frame_id=child,
                            translation=fm.Vector3(x=x, y=y, z=z),
                            rotation=fm.Quaternion(x=qx, y=qy, z=qz, w=w),
                        )
                    )
            out.append(fm.FrameTransforms(transforms=tfs).encode())
        return out


def _ns(t: float) -> int:
    """Simulated time in integer ns, as the log writer stamps it (``rint(t * 1e9)``)."""
    return int(np.rint(np.float64(t) * 1e9))


def _timestamp(ns: int):
    fm = _fg()
    return fm.Timestamp(sec=int(ns // 1_000_000_000), nsec=int(ns % 1_000_000_000))


def register(writer, stream: SceneStream) -> dict[str, int]:
    """``writer.add_channel`` for every scene channel; returns topic -> channel id."""
    ids = {}
    for topic, name, enc, data in stream.channels():
        ids[topic] = writer.add_channel(
            topic, schema_name=name, schema_encoding=enc, schema_data=data, message_encoding=_ENCODING
        )
    return ids


def write(writer, messages) -> None:
    """``writer.write_messages`` for each (topic, log_time_ns, payloads) of ``messages``."""
    for topic, log_time, payloads in messages:
        writer.write_messages(topic, log_time, payloads)
