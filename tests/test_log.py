"""The MCAP run log: schemas, fast encoding vs protobuf, round trips, killed runs, bad files."""

from __future__ import annotations

import io
import json
import os
import shutil

import numpy as np
import pytest
from google.protobuf import descriptor_pb2
from mcap.reader import NonSeekingReader, make_reader
from mcap.writer import CompressionType, Writer
from mcap_protobuf.decoder import DecoderFactory

from umsnn_mj.errors import ConfigError, LogError
from umsnn_mj.log import TOPICS, LogWriter, RunLog, proto, read_log
from umsnn_mj.log.bench import bench_log_writer

N = 1000
N_ALPHA = 5
CONFIG = {
    "plant": "manipulator",
    "preset": "default",
    "seed": 7,
    "gains": {"Lambda": [12.0, 30.0], "K1": 2.0},
    "gravity": False,
    "note": None,
}
MJCF = b"<mujoco model='arm'><worldbody/></mujoco>\n"


def make_steps(n=N, *, n_alpha=N_ALPHA, seed=0, specials=True, t0=0.0):
    """Random data for every topic; with ``specials``, NaN, +-Inf, 0.0 and -0.0 sprinkled in."""
    rng = np.random.default_rng(seed)
    t = t0 + np.arange(n) * 1e-3 + rng.uniform(0, 1e-4, n)  # not on a ns grid: tests the rounding
    data = {}
    for topic in TOPICS:
        data[topic] = {}
        for f in proto.topic_fields(topic, n_alpha):
            x = rng.standard_normal((n, f.size) if f.repeated else n)
            if specials:
                flat = x.reshape(-1)
                idx = rng.choice(flat.size, 8, replace=False)
                flat[idx] = [np.nan, np.inf, -np.inf, 0.0, -0.0, np.nan, 1e300, -5e-324]
            data[topic][f.name] = x
    return t, data


def sliced(t, data, a, b):
    return t[a:b], {tp: {k: v[a:b] for k, v in d.items()} for tp, d in data.items()}


def write_log(path, t, data, *, batches=(0, 1, 300, N), status=None, **kw):
    kw.setdefault("n_alpha", N_ALPHA)
    kw.setdefault("config", CONFIG)
    kw.setdefault("attachments", {"manipulator.xml": MJCF})
    with LogWriter(path, **kw) as w:
        for a, b in zip(batches[:-1], batches[1:]):
            w.write_steps(*sliced(t, data, a, b))
        w.finish(status if status is not None else {"diverged": False, "steps": len(t)})
    return path


def bits(x):
    return np.ascontiguousarray(x, dtype=np.float64).view(np.uint64)


@pytest.fixture
def tmp_log(tmp_path):
    t, data = make_steps()
    path = write_log(str(tmp_path / "log.mcap"), t, data, chunk_size=16 * 1024)  # many chunks
    return path, t, data


# ---------------------------------------------------------------------------- schemas, encoding


@pytest.mark.parametrize("topic", list(TOPICS))
def test_schema_is_proto3_with_t_then_fields(topic):
    cls = proto.message_class(topic)
    desc = cls.DESCRIPTOR
    assert desc.full_name == proto.message_name(topic)
    (fdp,) = descriptor_pb2.FileDescriptorSet.FromString(proto.file_descriptor_set(topic)).file
    assert desc.full_name.startswith("umsnn_mj.") and fdp.syntax == "proto3" and fdp.package == "umsnn_mj"
    assert [f.name for f in desc.fields] == ["t", *TOPICS[topic]]
    assert [f.number for f in desc.fields] == list(range(1, len(TOPICS[topic]) + 2))
    assert all(f.type == f.TYPE_DOUBLE for f in desc.fields)
    for f, size in zip(desc.fields[1:], TOPICS[topic].values()):
        assert f.is_repeated == (size == "alpha" or size > 1)
        if f.is_repeated:
            assert f.is_packed
    assert proto.file_descriptor_set(topic) == proto.file_descriptor_set(topic)  # deterministic


def test_message_names():
    assert proto.message_name("/state") == "umsnn_mj.State"
    assert proto.message_name("/reference") == "umsnn_mj.Reference"
    assert len({proto.message_name(tp) for tp in TOPICS}) == len(TOPICS)


@pytest.mark.parametrize("topic", list(TOPICS))
def test_fast_encoding_equals_protobuf_serializer(topic):
    """Without zeros (which proto3 omits) the numpy bytes are exactly SerializeToString's."""
    t, data = make_steps(50, specials=False, t0=1.0)
    codec = proto.TopicCodec(topic, N_ALPHA)
    buf = codec.encode(t, data[topic]).tobytes()
    cls = proto.message_class(topic)
    for i in range(len(t)):
        ref = proto.encode_reference(topic, t[i], {k: v[i] for k, v in data[topic].items()}, cls)
        assert buf[i * codec.size : (i + 1) * codec.size] == ref


@pytest.mark.parametrize("topic", list(TOPICS))
def test_fast_encoding_parses_identically_with_protobuf(topic):
    """With NaN, Inf, 0.0 and -0.0 the bytes parse to the same values, bit for bit."""
    t, data = make_steps(200)
    codec = proto.TopicCodec(topic, N_ALPHA)
    buf = codec.encode(t, data[topic]).tobytes()
    cls = proto.message_class(topic)
    for i in range(len(t)):
        msg = cls.FromString(buf[i * codec.size : (i + 1) * codec.size])
        assert bits(msg.t) == bits(t[i])
        for name, v in data[topic].items():
            assert np.array_equal(bits(np.asarray(getattr(msg, name))), bits(v[i]))
    back = codec.decode(buf)
    assert np.array_equal(bits(back["t"]), bits(t))
    for name, v in data[topic].items():
        assert np.array_equal(bits(back[name]), bits(v))


# ---------------------------------------------------------------------------- round trips


def test_round_trip_every_topic_exact(tmp_log):
    path, t, data = tmp_log
    log = read_log(path)
    assert isinstance(log, RunLog) and log.complete and log.path == path
    assert list(log.topics) == list(TOPICS)
    for topic, fields in data.items():
        assert list(log[topic]) == ["t", *fields]
        assert np.array_equal(bits(log[topic]["t"]), bits(t))
        for name, v in fields.items():
            assert log[topic][name].shape == v.shape and log[topic][name].dtype == np.float64
            assert np.array_equal(bits(log[topic][name]), bits(v)), (topic, name)
    assert log["/adaptation"]["alpha_hat"].shape == (N, N_ALPHA)
    assert log["/state"]["q"].shape == (N, 2) and log["/control"]["tau"].shape == (N,)


def test_protobuf_decoder_path_matches_numpy_path(tmp_log):
    path, _, _ = tmp_log
    fast, plain = read_log(path, decoder="numpy"), read_log(path, decoder="protobuf")
    assert list(fast.topics) == list(plain.topics)
    for topic in fast.topics:
        assert list(fast[topic]) == list(plain[topic])
        for name in fast[topic]:
            assert fast[topic][name].shape == plain[topic][name].shape
            assert np.array_equal(bits(fast[topic][name]), bits(plain[topic][name])), (topic, name)


def test_every_message_decodes_with_mcap_protobuf_decoder(tmp_log):
    """Only the file: mcap's reader with the protobuf DecoderFactory, log_time = round(t * 1e9)."""
    path, t, data = tmp_log
    seen = dict.fromkeys(TOPICS, 0)
    with open(path, "rb") as f:
        reader = make_reader(f, decoder_factories=[DecoderFactory()])
        summary = reader.get_summary()
        assert summary.statistics.message_count == N * len(TOPICS)
        assert {c.topic for c in summary.channels.values()} == set(TOPICS)
        for schema, channel, message, decoded in reader.iter_decoded_messages(log_time_order=False):
            topic = channel.topic
            i = seen[topic]
            assert schema.name == proto.message_name(topic) and schema.encoding == "protobuf"
            assert channel.message_encoding == "protobuf"
            assert message.log_time == round(t[i] * 1e9) == message.publish_time
            assert message.sequence == i
            assert bits(decoded.t) == bits(t[i])
            for name, v in data[topic].items():
                assert np.array_equal(bits(np.asarray(getattr(decoded, name))), bits(v[i]))
            seen[topic] += 1
    assert seen == dict.fromkeys(TOPICS, N)


def test_mcap_readers_validate_crcs_and_stream(tmp_log):
    """CRC-checked seeking read (via the summary) and a front-to-back stream read."""
    path, _, _ = tmp_log
    with open(path, "rb") as f:
        n_seek = sum(1 for _ in make_reader(f, validate_crcs=True).iter_messages())
    with open(path, "rb") as f:
        n_stream = sum(1 for _ in NonSeekingReader(f, validate_crcs=True).iter_messages())
    assert n_seek == n_stream == N * len(TOPICS)


def test_metadata_and_attachments_round_trip(tmp_log):
    path, _, _ = tmp_log
    log = read_log(path)
    assert log.config == CONFIG and log.plant == "manipulator"
    assert log.status == {"finished": True, "diverged": False, "steps": N}
    assert log.attachments == {"manipulator.xml": MJCF}
    with open(path, "rb") as f:  # and visible to plain mcap tools
        reader = make_reader(f)
        meta = {m.name: m.metadata for m in reader.iter_metadata()}
        atts = {a.name: (a.media_type, a.data) for a in reader.iter_attachments()}
    assert json.loads(meta["config"]["json"]) == CONFIG
    assert meta["config"]["json"] == json.dumps(CONFIG, sort_keys=True)
    assert atts == {"manipulator.xml": ("application/xml", MJCF)}


def test_same_inputs_give_identical_bytes(tmp_path):
    t, data = make_steps()
    a = write_log(str(tmp_path / "a.mcap"), t, data)
    b = write_log(str(tmp_path / "b.mcap"), t, data)
    assert open(a, "rb").read() == open(b, "rb").read()


@pytest.mark.parametrize("compression", ["lz4", ""])
def test_numpy_writer_equals_mcap_writer_bytes(tmp_path, compression):
    """The fast container against the mcap package's Writer: same file, byte for byte,
    across uneven batches and chunk boundaries that fall inside a step."""
    t, data = make_steps()
    kw = dict(compression=compression, chunk_size=10_000, batches=(0, 1, 2, 333, 334, N))
    a = write_log(str(tmp_path / "a.mcap"), t, data, backend="numpy", **kw)
    b = write_log(str(tmp_path / "b.mcap"), t, data, backend="mcap", **kw)
    assert open(a, "rb").read() == open(b, "rb").read()


@pytest.mark.parametrize("n_alpha", [1, 4])
def test_alpha_length_follows_n_alpha(tmp_path, n_alpha):
    t, data = make_steps(20, n_alpha=n_alpha)
    log = read_log(write_log(str(tmp_path / "l.mcap"), t, data, n_alpha=n_alpha, batches=(0, 20)))
    assert log["/adaptation"]["alpha_hat"].shape == (20, n_alpha)
    assert np.array_equal(bits(log["/adaptation"]["alpha_hat"]), bits(data["/adaptation"]["alpha_hat"]))


def test_subset_of_topics_and_empty_topics(tmp_path):
    t, data = make_steps(30)
    path = str(tmp_path / "l.mcap")
    with LogWriter(path, n_alpha=N_ALPHA, config={}) as w:
        w.write_steps(t[:10], {"/state": sliced(t, data, 0, 10)[1]["/state"]})
        w.write_steps(t[:0], {})
        w.write_steps(*sliced(t, data, 10, 30))
        w.finish({})
    log = read_log(path)
    assert len(log["/state"]["t"]) == 30 and len(log["/control"]["t"]) == 20
    assert np.array_equal(bits(log["/state"]["q"]), bits(data["/state"]["q"]))
    assert np.array_equal(bits(log["/control"]["tau"]), bits(data["/control"]["tau"][10:]))
    empty = str(tmp_path / "e.mcap")
    LogWriter(empty, n_alpha=N_ALPHA, config={}).finish()
    log = read_log(empty)
    assert log.complete and log["/state"]["q"].shape == (0, 2) and log["/nn"]["chi"].shape == (0,)


def test_generic_protobuf_file_falls_back_to_protobuf_decoding(tmp_path):
    """Messages serialized by protobuf itself (zeros omitted, so not the fixed layout),
    unchunked: read_log still decodes them, through mcap_protobuf."""
    t, data = make_steps(40)
    buf = io.BytesIO()
    w = Writer(buf, use_chunking=False, compression=CompressionType.NONE)
    w.start(library="another-tool")
    classes = {}
    for topic in TOPICS:
        sid = w.register_schema(proto.message_name(topic), "protobuf", proto.file_descriptor_set(topic))
        classes[topic] = (w.register_channel(topic, "protobuf", sid), proto.message_class(topic))
    for i in range(len(t)):
        for topic, (cid, cls) in classes.items():
            msg = proto.encode_reference(topic, t[i], {k: v[i] for k, v in data[topic].items()}, cls)
            w.add_message(cid, round(t[i] * 1e9), msg, round(t[i] * 1e9))
    w.finish()
    path = tmp_path / "other.mcap"
    path.write_bytes(buf.getvalue())
    log = read_log(path)
    assert log.complete and log.config == {}
    for topic, fields in data.items():
        for name, v in fields.items():
            assert np.array_equal(bits(log[topic][name]), bits(v)), (topic, name)
    with pytest.raises(LogError, match="fixed layout"):
        read_log(path, decoder="numpy")


# ---------------------------------------------------------------------------- killed runs, partial


def assert_prefix(log, t, data):
    for topic, fields in data.items():
        n = len(log[topic]["t"])
        assert 0 < n < len(t), topic
        assert np.array_equal(bits(log[topic]["t"]), bits(t[:n]))
        for name, v in fields.items():
            assert np.array_equal(bits(log[topic][name]), bits(v[:n])), (topic, name)


def test_truncated_file_reads_prefix(tmp_log, tmp_path):
    path, t, data = tmp_log
    blob = open(path, "rb").read()
    cut = tmp_path / "cut.mcap"
    cut.write_bytes(blob[: int(0.6 * len(blob))])
    log = read_log(cut)
    assert not log.complete
    assert log.config == CONFIG and log.attachments == {"manipulator.xml": MJCF} and log.status == {}
    assert_prefix(log, t, data)
    counts = {len(log[tp]["t"]) for tp in TOPICS}
    assert max(counts) - min(counts) <= 1  # cut between two messages of one step at most


def test_every_cut_point_reads_a_prefix_or_fails_cleanly(tmp_log, tmp_path):
    path, t, data = tmp_log
    blob = open(path, "rb").read()
    header_end = 8 + 9 + int.from_bytes(blob[9:17], "little")
    for k, cut in enumerate(np.linspace(9, len(blob) - 1, 37).astype(int).tolist() + [header_end]):
        p = tmp_path / f"cut{k}.mcap"
        p.write_bytes(blob[:cut])
        if cut < header_end:
            one_line_log_error(p)
            continue
        log = read_log(p)
        assert not log.complete and list(log.topics) == list(TOPICS)
        for topic, fields in data.items():
            n = len(log[topic]["t"])
            assert np.array_equal(bits(log[topic]["t"]), bits(t[:n]))
            for name, v in fields.items():
                if n:
                    assert np.array_equal(bits(log[topic][name]), bits(v[:n])), (topic, name)


def test_killed_writer_leaves_readable_partial(tmp_path):
    """What a killed process leaves: the .partial as it is on disk mid-run."""
    t, data = make_steps()
    path = str(tmp_path / "run.mcap")
    w = LogWriter(path, n_alpha=N_ALPHA, config=CONFIG, chunk_size=16 * 1024)
    w.write_steps(t, data)
    assert not os.path.exists(path) and os.path.exists(w.partial_path)
    killed = str(tmp_path / "killed.mcap.partial")
    shutil.copyfile(w.partial_path, killed)
    w.close()
    log = read_log(killed)
    assert not log.complete and log.config == CONFIG
    assert_prefix(log, t, data)
    with pytest.raises(LogError, match=r"\.partial exists"):
        read_log(str(tmp_path / "killed.mcap"))


def test_partial_is_renamed_only_on_finish(tmp_path):
    t, data = make_steps(10)
    path = str(tmp_path / "run.mcap")
    w = LogWriter(path, n_alpha=N_ALPHA, config=CONFIG)
    assert w.partial_path == path + ".partial"
    w.write_steps(t, data)
    assert not os.path.exists(path) and os.path.exists(w.partial_path)
    w.finish({"diverged": True, "reason": "torque", "max_tau": float("inf")})
    assert os.path.exists(path) and not os.path.exists(w.partial_path) and w.closed
    log = read_log(path)
    assert log.status == {"finished": True, "diverged": True, "reason": "torque", "max_tau": "inf"}
    with pytest.raises(ValueError, match="closed"):
        w.write_steps(t, data)
    w.close()  # no-op


def test_close_without_finish_is_valid_and_renamed(tmp_path):
    t, data = make_steps(10)
    path = str(tmp_path / "run.mcap")
    w = LogWriter(path, n_alpha=N_ALPHA, config=CONFIG)
    w.write_steps(t, data)
    w.close()
    log = read_log(path)
    assert log.complete and log.status == {"finished": False} and len(log["/state"]["t"]) == 10


def test_exception_in_with_block_still_closes(tmp_path):
    t, data = make_steps(10)
    path = str(tmp_path / "run.mcap")
    with pytest.raises(RuntimeError):
        with LogWriter(path, n_alpha=N_ALPHA, config=CONFIG) as w:
            w.write_steps(t, data)
            raise RuntimeError("boom")
    log = read_log(path)
    assert log.complete and log.status == {"finished": False, "error": "RuntimeError: boom"}


# ---------------------------------------------------------------------------- errors


def one_line_log_error(path) -> str:
    with pytest.raises(LogError) as err:
        read_log(path)
    msg = str(err.value)
    assert "\n" not in msg and str(path) in msg
    return msg


def test_bad_files_raise_one_line_log_error(tmp_path):
    assert "no such log file" in one_line_log_error(tmp_path / "missing.mcap")
    (tmp_path / "empty.mcap").write_bytes(b"")
    assert "empty" in one_line_log_error(tmp_path / "empty.mcap")
    (tmp_path / "junk.mcap").write_bytes(np.random.default_rng(0).bytes(5000))
    assert "not an MCAP file" in one_line_log_error(tmp_path / "junk.mcap")
    (tmp_path / "magic.mcap").write_bytes(b"\x89MCAP0\r\n")
    assert "no readable header" in one_line_log_error(tmp_path / "magic.mcap")
    (tmp_path / "dir.mcap").mkdir()
    one_line_log_error(tmp_path / "dir.mcap")


def test_other_programs_mcap_is_rejected(tmp_path):
    buf = io.BytesIO()
    w = Writer(buf)
    w.start(library="some-robot-logger")
    sid = w.register_schema("pose", "jsonschema", b'{"type": "object"}')
    cid = w.register_channel("/pose", "json", sid)
    w.add_message(cid, 0, b'{"x": 1}', 0)
    w.add_metadata("info", {"robot": "x"})
    w.finish()
    (tmp_path / "other.mcap").write_bytes(buf.getvalue())
    assert "not a umsnn_mj run log" in one_line_log_error(tmp_path / "other.mcap")


@pytest.mark.parametrize(
    "change, match",
    [
        (lambda t, d: d["/state"].update(q=d["/state"]["q"][:, :1]), r"/state q: shape \(10, 1\), expected \(10, 2\)"),
        (lambda t, d: d["/control"].update(tau=d["/control"]["tau"][:, None]), r"/control tau: shape"),
        (lambda t, d: d["/adaptation"].update(alpha_hat=np.zeros((10, 4))), r"/adaptation alpha_hat: shape"),
        (lambda t, d: d["/nn"].update(chi=np.zeros(9)), r"/nn chi: shape \(9,\), expected \(10,\)"),
        (lambda t, d: d["/nn"].pop("chi_hat"), r"/nn: missing field 'chi_hat'"),
        (lambda t, d: d["/nn"].update(extra=np.zeros(10)), r"/nn: unknown field"),
        (lambda t, d: d.update({"/nope": {}}), r"unknown topic '/nope'"),
        (lambda t, d: d["/state"].update(q=np.array([["a", "b"]] * 10)), r"/state q: not a float array"),
    ],
)
def test_bad_shapes_raise_value_error(tmp_path, change, match):
    t, data = make_steps(10)
    change(t, data)
    with LogWriter(str(tmp_path / "l.mcap"), n_alpha=N_ALPHA, config={}) as w:
        with pytest.raises(ValueError, match=match) as err:
            w.write_steps(t, data)
        assert "\n" not in str(err.value)


@pytest.mark.parametrize("t", [np.zeros((10, 1)), np.full(10, np.nan), -np.ones(10)])
def test_bad_times_raise_value_error(tmp_path, t):
    _, data = make_steps(10)
    with LogWriter(str(tmp_path / "l.mcap"), n_alpha=N_ALPHA, config={}) as w:
        with pytest.raises(ValueError, match="t must"):
            w.write_steps(t, data)


@pytest.mark.parametrize(
    "config, match",
    [
        ({"gains": {"K1": float("nan")}}, r"config\['gains'\]\['K1'\] is nan: NaN/Inf are not valid JSON"),
        ({"bounds": [1.0, float("inf")]}, r"config\['bounds'\]\[1\] is inf"),
        ({"f": object()}, r"config\['f'\] is a object, not JSON-serializable"),
        ({1: "a"}, r"key 1 is not a string"),
    ],
)
def test_config_must_be_finite_json(tmp_path, config, match):
    path = str(tmp_path / "l.mcap")
    with pytest.raises(ConfigError, match=match):
        LogWriter(path, n_alpha=N_ALPHA, config=config)
    assert not os.path.exists(path) and not os.path.exists(path + ".partial")


def test_config_accepts_numpy_scalars(tmp_path):
    path = str(tmp_path / "l.mcap")
    config = {"a": np.float64(0.5), "b": np.int64(3), "c": np.arange(2)}
    LogWriter(path, n_alpha=N_ALPHA, config=config).finish()
    assert read_log(path).config == {"a": 0.5, "b": 3, "c": [0, 1]}


@pytest.mark.parametrize("n_alpha", [0, 16, 2.0, True])
def test_bad_n_alpha(tmp_path, n_alpha):
    with pytest.raises(ValueError, match="n_alpha"):
        LogWriter(str(tmp_path / "l.mcap"), n_alpha=n_alpha, config={})


def test_bench_runs_small():
    out = bench_log_writer(1500, batch=500, verbose=False)
    assert out["numpy_lz4_total_us"] > 0 and out["numpy_lz4_encode_us"] > 0
    assert out["mcap_same_bytes"]
