"""The Foxglove 3D scene: decoded with the schemas it ships, checked against MuJoCo's own poses.

What Foxglove draws is the transform chain world -> ... -> body applied to each
primitive's pose; the tests compose that chain from the decoded messages and compare
it with ``mj_kinematics``' ``geom_xpos``/``geom_xmat``. Tolerance 1e-9 m: the chain is
a few quaternion products of unit quaternions, round-off is ~1e-15.
"""

from __future__ import annotations

import io

import numpy as np
import pytest
from google.protobuf import descriptor_pb2, descriptor_pool, message_factory
from mcap_shim import McapShim

from umsnn_mj.errors import ConfigError
from umsnn_mj.log.scene import (
    REFERENCE_SCENE_TOPIC,
    SCENE_TOPIC,
    TF_TOPIC,
    FrameClock,
    SceneStream,
    geom_rgba,
    register,
    write,
)
from umsnn_mj.plants import get_plant
from umsnn_mj.viz.video import GHOST_RGBA, GHOST_SCALE, sample_indices, synthetic_log

PLANTS = ["manipulator", "vibro-cart"]
TOL = 1e-9


def _classes(stream: SceneStream) -> dict[str, type]:
    """topic -> protobuf class, built only from the schema bytes each channel declares."""
    out = {}
    for topic, name, encoding, data in stream.channels():
        assert encoding == "protobuf"
        pool = descriptor_pool.DescriptorPool()
        for fdp in descriptor_pb2.FileDescriptorSet.FromString(data).file:
            pool.Add(fdp)
        out[topic] = message_factory.GetMessageClass(pool.FindMessageTypeByName(name))
    return out


def _stream(plant: str, **kw) -> SceneStream:
    return SceneStream(get_plant(plant).load_model(), plant, **kw)


def _world_frames(tf_msg) -> dict[str, tuple[np.ndarray, np.ndarray]]:
    """frame -> (position, quaternion w,x,y,z) in ``world``, composing parent -> child."""
    edges = {tf.child_frame_id: tf for tf in tf_msg.transforms}
    out = {"world": (np.zeros(3), np.array([1.0, 0, 0, 0]))}

    def resolve(name):
        if name not in out:
            tf = edges[name]
            p_pos, p_q = resolve(tf.parent_frame_id)
            r = tf.rotation
            t = tf.translation
            q = np.array([r.w, r.x, r.y, r.z])
            out[name] = (p_pos + _rot(p_q) @ np.array([t.x, t.y, t.z]), _qmul(p_q, q))
        return out[name]

    for name in edges:
        resolve(name)
    return out


def _qmul(a, b):
    w1, x1, y1, z1 = a
    w2, x2, y2, z2 = b
    return np.array(
        [
            w1 * w2 - x1 * x2 - y1 * y2 - z1 * z2,
            w1 * x2 + x1 * w2 + y1 * z2 - z1 * y2,
            w1 * y2 - x1 * z2 + y1 * w2 + z1 * x2,
            w1 * z2 + x1 * y2 - y1 * x2 + z1 * w2,
        ]
    )


def _rot(q):
    import mujoco

    m = np.zeros(9)
    mujoco.mju_quat2Mat(m, np.asarray(q, dtype=np.float64) / np.linalg.norm(q))
    return m.reshape(3, 3)


def _prim_pose(p):
    o = p.pose.orientation
    return (np.array([p.pose.position.x, p.pose.position.y, p.pose.position.z]), np.array([o.w, o.x, o.y, o.z]))


def test_channels_use_foxglove_schemas():
    import foxglove.messages as fm

    s = _stream("manipulator")
    ch = {c[0]: c for c in s.channels()}
    assert set(ch) == {TF_TOPIC, SCENE_TOPIC, REFERENCE_SCENE_TOPIC}
    assert ch[TF_TOPIC][1:] == ("foxglove.FrameTransforms", "protobuf", bytes(fm.FrameTransforms.get_schema().data))
    assert ch[SCENE_TOPIC][1] == ch[REFERENCE_SCENE_TOPIC][1] == "foxglove.SceneUpdate"
    assert set(c[0] for c in _stream("manipulator", ghost=False).channels()) == {TF_TOPIC, SCENE_TOPIC}


@pytest.mark.parametrize("plant", PLANTS)
def test_geometry_is_drawn_where_mujoco_has_it(plant):
    """Every visible geom, composed through the decoded transforms, sits at MuJoCo's
    geom_xpos with MuJoCo's orientation; the ghost does the same at q_d."""
    import mujoco

    s = _stream(plant)
    cls = _classes(s)
    scene = cls[SCENE_TOPIC].FromString(s.scene_update())
    ghost = cls[REFERENCE_SCENE_TOPIC].FromString(s.scene_update(reference=True))
    rng = np.random.default_rng(7)
    q = rng.uniform(-2, 2, size=(3, 2)) * [1.0, 0.2 if plant == "vibro-cart" else 1.0]
    q_d = q + rng.normal(scale=0.3, size=q.shape)
    msgs = s.on_chunk(np.array([0.0, 0.5, 1.0]), q, q_d)
    ((topic, times, payloads),) = msgs
    assert topic == TF_TOPIC and times.tolist() == [0, 500_000_000, 1_000_000_000]
    m, d = s.model, mujoco.MjData(s.model)
    for k, payload in enumerate(payloads):
        frames = _world_frames(cls[TF_TOPIC].FromString(payload))
        for entities, qq in ((scene.entities, q[k]), (ghost.entities, q_d[k])):
            d.qpos[:] = m.qpos0
            d.qpos[s.qadr] = qq
            mujoco.mj_kinematics(m, d)
            checked = 0
            for ent in entities:
                assert ent.frame_locked and ent.lifetime.seconds == 0 and ent.lifetime.nanos == 0
                f_pos, f_q = frames[ent.frame_id]
                geoms = [
                    mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_GEOM, n)
                    for n in dict((kv.key, kv.value) for kv in ent.metadata)["geoms"].split(",")
                ]
                centres = [f_pos + _rot(f_q) @ _prim_pose(p)[0] for p in list(ent.cubes) + list(ent.cylinders)]
                axes = [_rot(_qmul(f_q, _prim_pose(p)[1]))[:, 2] for p in list(ent.cubes) + list(ent.cylinders)]
                for g in geoms:
                    want = d.geom_xpos[g].copy()
                    if m.geom_type[g] == mujoco.mjtGeom.mjGEOM_PLANE:  # the cube's centre is 0.5 mm below
                        want -= d.geom_xmat[g].reshape(3, 3)[:, 2] * 0.5e-3
                    if m.geom_type[g] == mujoco.mjtGeom.mjGEOM_SPHERE:
                        sph = [f_pos + _rot(f_q) @ _prim_pose(p)[0] for p in ent.spheres]
                        assert min(np.linalg.norm(c - want) for c in sph) < TOL
                        checked += 1
                        continue
                    j = int(np.argmin([np.linalg.norm(c - want) for c in centres]))
                    assert np.linalg.norm(centres[j] - want) < TOL, m.geom(g).name
                    z = d.geom_xmat[g].reshape(3, 3)[:, 2]
                    assert abs(abs(axes[j] @ z) - 1) < TOL, m.geom(g).name
                    checked += 1
            assert checked >= 2


@pytest.mark.parametrize("plant", PLANTS)
def test_scene_has_every_body_and_a_scaled_translucent_ghost(plant):
    s = _stream(plant)
    cls = _classes(s)
    m = s.model
    scene = cls[SCENE_TOPIC].FromString(s.scene_update())
    ghost = cls[REFERENCE_SCENE_TOPIC].FromString(s.scene_update(reference=True))
    names = [m.body(b).name for b in range(1, m.nbody)]
    assert [e.frame_id for e in scene.entities] == ["world"] + names
    assert [e.frame_id for e in ghost.entities] == ["ref/" + n for n in names]
    for plant_ent, ghost_ent in zip(scene.entities[1:], ghost.entities):
        for kind in ("cubes", "spheres", "cylinders"):
            a, b = getattr(plant_ent, kind), getattr(ghost_ent, kind)
            assert len(a) == len(b)
            for pa, pb in zip(a, b):
                c = pb.color
                assert (c.r, c.g, c.b, c.a) == pytest.approx(GHOST_RGBA)
                assert pb.size.x == pytest.approx(GHOST_SCALE * pa.size.x)
    tf = cls[TF_TOPIC].FromString(s.on_chunk([0.0], [[0.1, 0.2]], [[0.3, 0.4]])[0][2][0])
    children = [t.child_frame_id for t in tf.transforms]
    assert children == names + ["ref/" + n for n in names]


def test_colours_are_what_mujoco_draws():
    s = _stream("manipulator")
    m = s.model
    import mujoco

    link1 = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_GEOM, "link1")
    assert geom_rgba(m, link1) == pytest.approx((0.85, 0.45, 0.15, 1.0))
    table = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_GEOM, "table")
    r, g, b, a = geom_rgba(m, table)  # the checker's mean: between .15/.2/.25 and .2/.3/.4
    assert 0.15 <= r <= 0.3 and 0.2 <= g <= 0.4 and 0.25 <= b <= 0.5 and a == 1.0


@pytest.mark.parametrize("plant", PLANTS)
def test_frames_follow_the_video_timing_and_any_split_gives_the_same_bytes(plant):
    log = synthetic_log(plant, duration=2.0, dt=0.001)
    t, q, q_d = log["/state"]["t"], log["/state"]["q"], log["/reference"]["q_d"]
    whole = _stream(plant).on_chunk(t, q, q_d)[0]
    n_frames = 121  # 2 s at 60 Hz: t = 0, 1/60, ..., 2
    assert len(whole[2]) == n_frames
    frames = np.arange(n_frames) / 60.0
    assert whole[1].tolist() == np.rint(t[sample_indices(t, frames)] * 1e9).astype(np.uint64).tolist()
    rng = np.random.default_rng(3)
    for _ in range(3):
        cuts = np.sort(rng.choice(np.arange(1, len(t)), size=25, replace=False))
        s = _stream(plant)
        times, payloads = [], []
        for a, b in zip(np.r_[0, cuts], np.r_[cuts, len(t)]):
            for _topic, lt, pl in s.on_chunk(t[a:b], q[a:b], q_d[a:b]):
                times += lt.tolist()
                payloads += pl
        assert times == whole[1].tolist()
        assert payloads == whole[2]
    # one sample per chunk, too
    s = _stream(plant)
    one = [
        p
        for k in range(0, len(t), 1)
        for _, _, pls in s.on_chunk(t[k : k + 1], q[k : k + 1], q_d[k : k + 1])
        for p in pls
    ]
    assert one == whole[2]


def test_a_sparse_log_gives_one_frame_per_sample_and_rate_is_configurable():
    t = np.arange(0, 1.0 + 1e-9, 0.05)  # 20 Hz samples
    q = np.zeros((len(t), 2))
    ((_, lt, pl),) = _stream("manipulator").on_chunk(t, q, q)
    assert lt.tolist() == np.rint(t * 1e9).astype(np.uint64).tolist()  # no repeats
    ((_, lt, _),) = _stream("manipulator", rate_hz=10).on_chunk(t, q, q)
    assert len(lt) == 11
    with pytest.raises(ConfigError):
        FrameClock(0)


def test_nonfinite_rows_show_the_last_finite_pose():
    s = _stream("vibro-cart")
    cls = _classes(s)
    t = np.array([0.0, 1 / 60, 2 / 60])
    q = np.array([[0.3, 0.01], [np.nan, np.nan], [np.inf, 0.0]])
    ((_, _, pl),) = s.on_chunk(t, q, q)
    msgs = [cls[TF_TOPIC].FromString(p) for p in pl]
    assert len(msgs) == 3
    for m in msgs[1:]:
        for a, b in zip(m.transforms, msgs[0].transforms):
            assert (a.translation, a.rotation) == (b.translation, b.rotation)


def test_same_inputs_same_bytes():
    log = synthetic_log("vibro-cart", duration=0.5, dt=0.001)
    args = (log["/state"]["t"], log["/state"]["q"], log["/reference"]["q_d"])
    a, b = _stream("vibro-cart"), _stream("vibro-cart")
    assert a.initial()[0][2] == b.initial()[0][2]
    assert a.on_chunk(*args)[0][2] == b.on_chunk(*args)[0][2]


def test_an_mcap_with_the_scene_reads_back_with_its_schemas():
    """Through mcap's reader and mcap_protobuf's decoder (what any MCAP tool does)."""
    from mcap.reader import make_reader
    from mcap_protobuf.decoder import DecoderFactory

    s = _stream("manipulator")
    log = synthetic_log("manipulator", duration=0.5, dt=0.001)
    buf = io.BytesIO()
    w = McapShim(buf)
    register(w, s)
    write(w, s.initial())
    write(w, s.on_chunk(log["/state"]["t"], log["/state"]["q"], log["/reference"]["q_d"]))
    w.finish()
    buf.seek(0)
    reader = make_reader(buf, decoder_factories=[DecoderFactory()])
    counts = {}
    for _schema, channel, message, decoded in reader.iter_decoded_messages():
        counts[channel.topic] = counts.get(channel.topic, 0) + 1
        if channel.topic == SCENE_TOPIC:
            assert len(decoded.entities) == 3
        if channel.topic == TF_TOPIC:
            assert len(decoded.transforms) == 4
            ts = decoded.transforms[0].timestamp
            assert ts.seconds * 10**9 + ts.nanos == message.log_time
    assert counts == {SCENE_TOPIC: 1, REFERENCE_SCENE_TOPIC: 1, TF_TOPIC: 31}
