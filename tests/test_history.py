"""The plant's streamed history (issue 16): bounded memory, complete at close, readable
after a SIGKILL up to the last flushed block. No ROS needed."""
import json
import signal
import subprocess
import sys
import textwrap
import tracemalloc
import zipfile
from pathlib import Path

import numpy as np
import pytest

from maglev_interfaces.lockstep import RecentStamps
from maglev_sim.history import (COLUMNS, HistoryError, HistoryWriter, NullHistory,
                                open_history, read_history, recover, stream_path, stream_rows)


def _sample(k):
    """Sample k: distinct, exactly representable values in every column."""
    return (k * 1e-3, 0.01 + k * 1e-6 + np.arange(16) * 1e-7, np.full(16, -k * 1e-4),
            20.0 + np.arange(16) + k, 100.0 + k)


def _check_rows(arrays, n):
    assert {name for name, _ in COLUMNS} == set(arrays)
    assert arrays["t"].shape == (n,) and arrays["speed"].shape == (n,)
    for name in ("gaps", "gap_rates", "currents"):
        assert arrays[name].shape == (n, 16)
    for k in (0, n // 2, n - 1):
        t, g, gr, c, v = _sample(k)
        assert arrays["t"][k] == t and arrays["speed"][k] == v
        np.testing.assert_array_equal(arrays["gaps"][k], g)
        np.testing.assert_array_equal(arrays["gap_rates"][k], gr)
        np.testing.assert_array_equal(arrays["currents"][k], c)


def test_clean_close_gives_a_complete_npz(tmp_path):
    path = tmp_path / "plant_history.npz"
    w = HistoryWriter(path, {"model": "nonlinear", "names": ["f1m1"]}, block_rows=7, flush_period_s=0)
    n = 7 * 5 + 3                                   # five full blocks and a partial one
    for k in range(n):
        w.append(*_sample(k))
    assert stream_rows(path) == 35                  # full blocks are on disk as they fill
    w.close({"steps": n - 1, "status": "finished"})
    assert path.exists() and not stream_path(path).exists()
    with np.load(path) as h:                        # the .npz contract of numpy.savez
        _check_rows({name: h[name] for name, _ in COLUMNS}, n)
        meta = json.loads(str(h["meta"]))
    assert meta["steps"] == n - 1 and meta["status"] == "finished" and meta["model"] == "nonlinear"
    arrays, meta2 = read_history(path)
    _check_rows(arrays, n)
    assert meta2["history_complete"] is True


def test_empty_history_is_readable(tmp_path):
    path = tmp_path / "h.npz"
    HistoryWriter(path).close({"steps": 0, "status": "startup failed"})
    arrays, meta = read_history(path)
    assert arrays["t"].shape == (0,) and arrays["gaps"].shape == (0, 16)
    assert meta["status"] == "startup failed"


WRITER = textwrap.dedent(r'''
    import sys
    import numpy as np
    from maglev_sim.history import HistoryWriter
    sys.path.insert(0, sys.argv[2])
    from test_history import _sample
    w = HistoryWriter(sys.argv[1], {"model": "nonlinear", "control_rate_hz": 1000.0},
                      block_rows=100, flush_period_s=0)
    for k in range(530):        # five blocks flushed, 30 samples held in memory
        w.append(*_sample(k))
    print(w.flushed_rows, flush=True)
    sys.stdin.read()            # killed here, never closed
''')


def test_sigkill_leaves_history_up_to_the_last_flush(tmp_path):
    path = tmp_path / "plant_history.npz"
    p = subprocess.Popen([sys.executable, "-c", WRITER, str(path), str(Path(__file__).parent)],
                         stdin=subprocess.PIPE, stdout=subprocess.PIPE, text=True)
    assert p.stdout.readline().strip() == "500"
    p.send_signal(signal.SIGKILL)
    p.wait()
    assert p.returncode == -signal.SIGKILL
    assert not path.exists() and stream_path(path).exists()
    assert stream_rows(path) == 500
    arrays, meta = read_history(path)
    _check_rows(arrays, 500)
    assert meta["history_complete"] is False and meta["status"] == "killed"
    assert meta["steps"] == 499 and meta["sim_time_s"] == pytest.approx(0.499)
    assert meta["model"] == "nonlinear"              # the start metadata survives the kill
    # a block torn by the kill (header and half its payload written) is dropped
    with open(stream_path(path), "ab") as f:
        f.write(b"BLCK" + (100).to_bytes(4, "little") + b"\0" * 16 + b"\x01" * 9000)
    arrays, meta = read_history(path)
    assert len(arrays["t"]) == 500 and "cut short" in meta["error"]
    # recover() turns the stream into the .npz numpy.load reads
    assert recover(path) == path
    assert not stream_path(path).exists()
    with np.load(path) as h:
        assert h["gaps"].shape == (500, 16)
        assert json.loads(str(h["meta"]))["history_complete"] is False


def test_damaged_block_ends_the_history_there(tmp_path):
    path = tmp_path / "h.npz"
    w = HistoryWriter(path, block_rows=10, flush_period_s=0)
    for k in range(30):
        w.append(*_sample(k))
    # not closed: flip one byte of the second block's payload
    part = stream_path(path)
    raw = bytearray(part.read_bytes())
    first_block = raw.index(b"BLCK")
    second = raw.index(b"BLCK", first_block + 4)
    raw[second + 24 + 5] ^= 0xFF
    part.write_bytes(bytes(raw))
    arrays, meta = read_history(path)
    assert len(arrays["t"]) == 10 and "CRC" in meta["error"]


def test_writer_memory_is_one_block(tmp_path):
    """Bounded memory: 20 blocks appended cost no more traced memory than about one block."""
    w = HistoryWriter(tmp_path / "h.npz", block_rows=500, flush_period_s=0)
    block_bytes = 500 * 50 * 8
    s = _sample(1)
    tracemalloc.start()
    try:
        base = tracemalloc.get_traced_memory()[0]
        for k in range(500 * 20):
            w.append(*s)
        grown = tracemalloc.get_traced_memory()[0] - base
        peak = tracemalloc.get_traced_memory()[1] - base
    finally:
        tracemalloc.stop()
    assert w.flushed_rows == 10_000
    assert grown < 0.1 * block_bytes, grown       # nothing kept per sample
    assert peak < 1.5 * block_bytes, peak          # a flush copies at most one block
    w.close()


def test_no_history_file_keeps_nothing(tmp_path):
    h = open_history("")
    assert isinstance(h, NullHistory)
    h.append(*_sample(0))
    assert h.close({}) is None and list(tmp_path.iterdir()) == []


def test_errors_name_the_file(tmp_path):
    with pytest.raises(HistoryError, match="no_such_dir"):
        HistoryWriter(tmp_path / "no_such_dir" / "h.npz")
    with pytest.raises(HistoryError, match="no such file"):
        read_history(tmp_path / "missing.npz")
    bad = tmp_path / "bad.npz.part"
    bad.write_bytes(b"not a history")
    with pytest.raises(HistoryError, match="not a maglev history stream"):
        read_history(bad)
    broken = tmp_path / "broken.npz"
    broken.write_bytes(b"PK garbage")
    with pytest.raises(HistoryError, match="unreadable"):
        read_history(broken)


def test_a_new_writer_replaces_an_old_history(tmp_path):
    path = tmp_path / "h.npz"
    w = HistoryWriter(path)
    w.append(*_sample(0))
    w.close({})
    w2 = HistoryWriter(path)         # a new run: the old .npz must not be read as its result
    assert not path.exists()
    for k in range(3):
        w2.append(*_sample(k))
    w2.close({})
    assert len(read_history(path)[0]["t"]) == 3
    assert zipfile.is_zipfile(path)


def test_recent_stamps_are_bounded():
    r = RecentStamps(maxlen=100, keep_first=5)
    for ns in range(10_000):
        r.add(ns)
        r.add(ns)                    # added twice: counted once
    assert len(r) == 10_000 and r.count == 10_000
    assert 9_999 in r and 9_900 in r and 9_899 not in r and 0 not in r
    assert list(r) == [0, 1, 2, 3, 4]
    assert len(r._set) == 100


def test_maglev_history_reports_and_recovers_a_killed_stream(tmp_path, capsys):
    from maglev_bringup import cli
    path = tmp_path / "plant_history.npz"
    w = HistoryWriter(path, {"model": "linear"}, block_rows=10, flush_period_s=0)
    for k in range(25):
        w.append(*_sample(k))            # never closed: as a killed plant leaves it
    assert cli.main(["history", str(path)]) == 0
    out = capsys.readouterr().out
    assert "20 samples" in out and "INCOMPLETE" in out and "status killed" in out
    assert cli.main(["history", str(path), "--recover", "--json"]) == 0
    rep = json.loads(capsys.readouterr().out)
    assert rep["rows"] == 20 and rep["complete"] is False and rep["t_last_s"] == pytest.approx(0.019)
    assert path.exists() and not stream_path(path).exists()
    # nothing left to recover, and a missing file: one-line errors, exit 2
    assert cli.main(["history", str(path), "--recover"]) == 2
    assert "no stream to recover" in capsys.readouterr().err
    assert cli.main(["history", str(tmp_path / "nope.npz")]) == 2
    assert "no such file" in capsys.readouterr().err


def _fill(h, n, dt=1e-3):
    rows = []
    for k in range(n):
        t = k * dt
        g = 0.01 + 1e-6 * np.arange(16) + t
        h.append(t, g, g * 2, g * 3, 100.0 + t)
        rows.append(t)
    return np.array(rows)


@pytest.mark.parametrize("limits,segments", [({"max_duration_s": 1.0}, 4), ({"max_bytes": 400 * 1000}, 4)])
def test_rotated_history_reads_back_whole_and_by_segment(tmp_path, limits, segments):
    """plant parameters history_max_bytes / history_max_duration_s: segments plant_history_i.npz,
    each a history of its own; the index (history_file itself) reads as the unrotated history,
    sample for sample; nothing of an earlier run's segments is mixed in."""
    from maglev_sim.history import open_history, read_history, segment_path
    path = tmp_path / "plant_history.npz"
    segment_path(path, 7).write_bytes(b"an earlier run's segment")   # not ours: removed at start
    h = open_history(str(path), {"model": "nonlinear"}, **limits)
    t = _fill(h, 3500)
    h.close({"status": "finished"})
    arrays, meta = read_history(path)
    assert np.array_equal(arrays["t"], t) and arrays["gaps"].shape == (3500, 16)
    assert meta["segments"] == [f"plant_history_{i}.npz" for i in range(segments)]
    assert meta["status"] == "finished" and meta["history_complete"]
    assert not segment_path(path, 7).exists()
    total = 0
    for i in range(segments):
        a, m = read_history(segment_path(path, i))
        assert m["segment"] == i and len(a["t"]) <= 1000
        assert np.array_equal(a["t"], t[total:total + len(a["t"])])
        total += len(a["t"])
    assert total == 3500


def test_rotated_history_of_a_killed_plant(tmp_path):
    """No close (SIGKILL): the segments on disk read back to their last flush; recover() makes the
    index from them (history_complete false)."""
    from maglev_sim.history import open_history, read_history, recover
    path = tmp_path / "plant_history.npz"
    h = open_history(str(path), {"model": "nonlinear"}, max_duration_s=1.0, block_rows=100)
    t = _fill(h, 2550)
    h.flush()
    arrays, meta = read_history(path)                 # no index: the segments as they are
    assert np.array_equal(arrays["t"], t) and not meta["history_complete"]
    assert meta["steps"] == 2549 and meta["sim_time_s"] == t[-1]      # the run's, not a segment's
    assert recover(path) == path
    arrays, meta = read_history(path)
    assert np.array_equal(arrays["t"], t) and not meta["history_complete"]
    assert meta["segments"] == ["plant_history_0.npz", "plant_history_1.npz", "plant_history_2.npz"]
