"""The streaming reader: windows, topic selection, every k-th sample, pieces, truncated files."""

from __future__ import annotations

import numpy as np
import pytest

from umsnn_mj.errors import ConfigError, LogError, UmsnnError
from umsnn_mj.log import (
    TOPICS,
    EmptyWindowError,
    LogWriter,
    iter_log,
    open_log,
    proto,
    read_log,
)

N = 3000
N_ALPHA = 5
CONFIG = {"plant": "manipulator", "preset": "default", "seed": 0}


def make_steps(n=N, *, seed=0):
    rng = np.random.default_rng(seed)
    t = np.arange(n) * 1e-3 + rng.uniform(0, 1e-4, n)  # off the ns grid: the window rounds like the writer
    data = {
        tp: {f.name: rng.standard_normal((n, f.size) if f.repeated else n) for f in proto.topic_fields(tp, N_ALPHA)}
        for tp in TOPICS
    }
    return t, data


def write(path, t, data, *, chunk_size=16 * 1024, batch=700):
    with LogWriter(str(path), n_alpha=N_ALPHA, config=CONFIG, chunk_size=chunk_size) as w:
        for a in range(0, len(t), batch):
            w.write_steps(t[a : a + batch], {tp: {k: v[a : a + batch] for k, v in d.items()} for tp, d in data.items()})
        w.finish({"diverged": False})
    return str(path)


def bits(x):
    return np.ascontiguousarray(x, dtype=np.float64).view(np.uint64)


def expected(t, data, topic, keep):
    out = {"t": t[keep]}
    out.update({k: v[keep] for k, v in data[topic].items()})
    return out


def same(got: dict, want: dict, what=""):
    assert set(got) == set(want), what
    for k, v in want.items():
        assert got[k].shape == v.shape, (what, k)
        assert np.array_equal(bits(got[k]), bits(v)), (what, k)


@pytest.fixture(scope="module")
def logs(tmp_path_factory):
    """A complete log of many chunks and the same bytes cut short (a killed run)."""
    tmp = tmp_path_factory.mktemp("stream")
    t, data = make_steps()
    path = write(tmp / "log.mcap", t, data)
    with open(path, "rb") as f:
        blob = f.read()
    cut = tmp / "cut.mcap"
    cut.write_bytes(blob[: int(0.8 * len(blob))])
    return path, str(cut), t, data


def _ns(x):
    return np.rint(np.asarray(x) * 1e9).astype(np.int64)


def test_complete_log_is_read_through_its_index(logs):
    path, cut, _, _ = logs
    with open_log(path) as lf:
        assert lf.indexed and lf.complete and len(lf._chunks) > 10
        assert lf.message_counts() == dict.fromkeys(TOPICS, N)
    with open_log(cut) as lf:
        assert not lf.indexed and not lf.complete and lf.message_counts() is None
        assert lf.config == CONFIG


@pytest.mark.parametrize("which", ["complete", "truncated"])
def test_windows_return_exactly_the_samples_inside(logs, which):
    """Both ends inclusive, compared in integer ns; windows that start/end inside a chunk,
    on a chunk's first/last message, between chunks, and one sample wide."""
    path, cut, t, data = logs
    src = path if which == "complete" else cut
    with open_log(path) as lf:
        bounds = [(c.message_start_time, c.message_end_time) for c in lf._chunks]
    lt = _ns(t)
    whole = read_log(src)
    n_have = {tp: len(whole[tp]["t"]) for tp in TOPICS}  # the truncated file holds a prefix
    windows = [(0.2, 0.9), (1.2345, 1.2346), (t[17], t[17]), (t[100], t[2500])]
    for a, b in bounds[3:6]:
        windows += [(a / 1e9, b / 1e9), (a / 1e9 + 1e-4, b / 1e9 - 1e-4), ((a - 1) / 1e9, (a + 1) / 1e9)]
    windows += [(None, 0.5), (2.5, None)]
    for start, end in windows:
        lo = -np.inf if start is None else round(start * 1e9)
        hi = np.inf if end is None else round(end * 1e9)
        keep = np.flatnonzero((lt >= lo) & (lt <= hi))
        if not np.any(keep < n_have["/state"]):
            continue
        log = read_log(src, start=start, end=end)
        for tp in TOPICS:
            same(log[tp], expected(t, data, tp, keep[keep < n_have[tp]]), (which, start, end, tp))


def test_one_sample_window_on_its_exact_time(logs):
    path, _, t, data = logs
    log = read_log(path, ["/control"], start=t[1234], end=t[1234])
    same(log["/control"], expected(t, data, "/control", [1234]))


def test_empty_window_is_a_one_line_error(logs):
    path, cut, t, _ = logs
    for src in (path, cut):
        for start, end in ((10.0, 20.0), (-5.0, -1.0), ((t[10] + t[11]) / 2 + 1e-7, (t[10] + t[11]) / 2 + 2e-7)):
            with pytest.raises(EmptyWindowError) as err:
                read_log(src, start=start, end=end)
            msg = str(err.value)
            assert "\n" not in msg and "no samples" in msg and src in msg
            assert isinstance(err.value, UmsnnError) and isinstance(err.value, LogError)
        with pytest.raises(EmptyWindowError):
            list(iter_log(src, start=10.0, end=20.0))
    with pytest.raises(ConfigError, match="after its end"):
        read_log(path, start=2.0, end=1.0)
    with pytest.raises(ConfigError, match="finite"):
        read_log(path, start=float("nan"))


def test_every_keeps_every_kth_sample_of_the_selection(logs):
    path, _, t, data = logs
    for k in (1, 7, 1000):
        log = read_log(path, every=k)
        for tp in TOPICS:
            same(log[tp], expected(t, data, tp, np.arange(0, N, k)), (k, tp))
    lt = _ns(t)
    keep = np.flatnonzero((lt >= round(0.5 * 1e9)) & (lt <= round(2.2 * 1e9)))[::13]
    log = read_log(path, start=0.5, end=2.2, every=13)
    same(log["/nn"], expected(t, data, "/nn", keep))
    for bad in (0, -1, 1.5, True):
        with pytest.raises(ConfigError, match="every"):
            read_log(path, every=bad)


def test_topic_selection(logs):
    path, cut, t, data = logs
    log = read_log(path, ["/nn", "/state"])
    assert set(log.topics) == {"/nn", "/state"}
    same(log["/nn"], expected(t, data, "/nn", np.arange(N)))
    assert list(read_log(path, "/control").topics) == ["/control"]
    for src in (path, cut):
        with pytest.raises(LogError, match=r"no topic /nope in this log; it has /state") as err:
            read_log(src, ["/nope"])
        assert "\n" not in str(err.value)


@pytest.mark.parametrize("which", ["complete", "truncated"])
def test_pieces_are_aligned_and_add_up_to_the_read(logs, which):
    path, cut, _, _ = logs
    src = path if which == "complete" else cut
    whole = read_log(src, start=0.3, end=2.7)
    pieces = list(iter_log(src, start=0.3, end=2.7))
    assert len(pieces) > 5
    for p in pieces:
        assert set(p) == set(TOPICS)
        ts = [p[tp]["t"] for tp in TOPICS]
        if which == "complete":  # one step's 7 messages are always in the same piece
            assert all(np.array_equal(ts[0], x) for x in ts[1:])
    for tp in TOPICS:
        for k in whole[tp]:
            assert np.array_equal(bits(np.concatenate([p[tp][k] for p in pieces])), bits(whole[tp][k]))


def test_truncated_log_reads_its_prefix_by_a_forward_scan(logs):
    _, cut, t, data = logs
    log = read_log(cut)
    assert not log.complete and log.config == CONFIG and log.status == {}
    n = len(log["/state"]["t"])
    assert 0.5 * N < n < N
    same(log["/state"], expected(t, data, "/state", np.arange(n)))
    with open_log(cut) as lf:
        counts = lf.count_messages()
        assert counts["/state"] == n and not lf.complete


def test_protobuf_decoder_agrees_on_a_window(logs):
    path, _, _, _ = logs
    fast = read_log(path, ["/adaptation", "/disturbance"], start=1.0, end=1.05)
    plain = read_log(path, ["/adaptation", "/disturbance"], start=1.0, end=1.05, decoder="protobuf")
    for tp in fast.topics:
        same(plain[tp], fast[tp], tp)


def test_window_reads_only_the_chunks_it_needs(logs, monkeypatch):
    """Through the index a short window decompresses a chunk or two, not the file."""
    from umsnn_mj.log import reader

    path, _, _, _ = logs
    calls = []
    real = reader._decompress
    monkeypatch.setattr(reader, "_decompress", lambda *a: calls.append(1) or real(*a))
    with open_log(path) as lf:
        n_chunks = len(lf._chunks)
        lf.read(start=1.5, end=1.51)
    assert 1 <= len(calls) <= 2 < n_chunks


def test_complete_log_locates_messages_by_its_message_index(logs, monkeypatch):
    """Through the index no chunk's records are walked one by one; a cut file is walked."""
    from umsnn_mj.log import reader

    path, cut, t, data = logs
    walked = []
    real = reader._Walker.walk
    monkeypatch.setattr(reader._Walker, "walk", lambda self, d: walked.append(1) or real(self, d))
    log = read_log(path, start=0.5, end=1.5)
    assert not walked
    lt = _ns(t)
    same(log["/errors"], expected(t, data, "/errors", np.flatnonzero((lt >= 5e8) & (lt <= 15e8))))
    read_log(cut, start=0.5, end=1.5)
    assert walked


@pytest.mark.parametrize("indexes", ["all", "chunks only"])
def test_other_writers_files_read_the_same(tmp_path, indexes):
    """The mcap package's Writer (zstd, small chunks), with or without message indexes."""
    from mcap.writer import CompressionType, IndexType, Writer

    t, data = make_steps(600)
    kinds = IndexType.ALL if indexes == "all" else IndexType.CHUNK | IndexType.METADATA
    path = tmp_path / "other.mcap"
    with open(path, "wb") as f:
        w = Writer(f, chunk_size=4096, compression=CompressionType.ZSTD, index_types=kinds)
        w.start(library="another-writer")
        cids = {}
        for tp in TOPICS:
            sid = w.register_schema(proto.message_name(tp), "protobuf", proto.file_descriptor_set(tp))
            cids[tp] = w.register_channel(tp, "protobuf", sid)
        codecs = {tp: proto.TopicCodec(tp, N_ALPHA) for tp in TOPICS}
        blobs = {tp: codecs[tp].encode(t, data[tp]).tobytes() for tp in TOPICS}
        for i in range(len(t)):
            lt = round(t[i] * 1e9)
            for tp in TOPICS:
                size = codecs[tp].size
                w.add_message(cids[tp], lt, blobs[tp][i * size : (i + 1) * size], lt, sequence=i)
        w.add_metadata("config", {"json": '{"plant": "manipulator"}'})
        w.finish()
    with open_log(path) as lf:
        assert lf.indexed and len(lf._chunks) > 10
    lt = _ns(t)
    keep = np.flatnonzero((lt >= round(0.2 * 1e9)) & (lt <= round(0.45 * 1e9)))
    log = read_log(path, start=0.2, end=0.45)
    for tp in TOPICS:
        same(log[tp], expected(t, data, tp, keep), tp)
