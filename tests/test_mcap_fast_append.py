"""The recorder's message append (mcap_fast.MessageAppender, used by mcap_log.BagWriter) writes the bytes mcap's own
``Writer.add_message`` writes: whole files compared, for several channels, log times out of
order, chunks completed by size, by flush, and a bag split into files; and the files read back
with the mcap reader and rosbags message for message."""
import random

import pytest

from maglev_log import mcap_log


def _record(path, fast: bool, monkeypatch, chunk_size=4096, max_bag_size=0):
    if not fast:
        monkeypatch.setattr(mcap_log, "_message_appender", lambda writer: None)
    w = mcap_log.BagWriter(path, chunk_size=chunk_size, max_bag_size=max_bag_size)
    w.start_wall_ns = 1_700_000_000_000_000_000       # the metadata's wall clock, the same in both
    recs = [w.add_topic(f"/maglev/car{i // 4 + 1}/frame{i % 4 + 1}/voltage", "sensor_msgs/msg/JointState")
            for i in range(12)]
    recs.append(w.add_topic("/maglev/aero", "geometry_msgs/msg/WrenchStamped"))
    rng = random.Random(7)
    written = []
    for k in range(3000):
        rec = recs[rng.randrange(len(recs))]
        log = 10**9 + 1000 * k + rng.randrange(-3000, 3000)     # receive order is not time order
        data = bytes(rng.randrange(256) for _ in range(rng.randrange(0, 200)))
        seq = rng.randrange(2**32)
        w.write(rec, log, data, log - rng.randrange(1000), seq)
        written.append((rec.name, log, data))
        if k in (500, 501, 1700):
            w.flush()                          # a chunk completed early (the recorder's flush)
    w.close()
    monkeypatch.undo()
    return w, written


@pytest.mark.parametrize("chunk_size,max_bag_size", [(4096, 0), (1 << 20, 0), (4096, 120_000)])
def test_fast_append_writes_the_librarys_bytes(tmp_path, monkeypatch, chunk_size, max_bag_size):
    """Every file of the bag byte for byte equal to what Writer.add_message gives."""
    slow, _ = _record(tmp_path / "slow" / "bag", False, monkeypatch, chunk_size, max_bag_size)
    fast, _ = _record(tmp_path / "fast" / "bag", True, monkeypatch, chunk_size, max_bag_size)
    assert fast._append is not None and slow._append is None     # both paths taken
    slow_files = sorted((tmp_path / "slow" / "bag").glob("*.mcap"))
    fast_files = sorted((tmp_path / "fast" / "bag").glob("*.mcap"))
    assert [f.name for f in slow_files] == [f.name for f in fast_files]
    if max_bag_size:
        assert len(fast_files) > 1                                  # the split was exercised
    for a, b in zip(slow_files, fast_files):
        assert a.read_bytes() == b.read_bytes(), f"{b.name} differs from mcap's own"


def test_fast_append_reads_back_with_mcap_and_rosbags(tmp_path, monkeypatch):
    """What was written comes back, every message, in the channel it was written to."""
    from mcap.reader import make_reader
    _, written = _record(tmp_path / "bag", True, monkeypatch)
    (path,) = sorted((tmp_path / "bag").glob("*.mcap"))
    with open(path, "rb") as f:
        reader = make_reader(f)
        got = sorted((ch.topic, m.log_time, m.data) for _, ch, m in reader.iter_messages())
        summary = reader.get_summary()
    assert got == sorted(written)
    assert summary.statistics.message_count == len(written)
    assert summary.statistics.message_start_time == min(t for _, t, _ in written)
    assert summary.statistics.message_end_time == max(t for _, t, _ in written)
    rosbags = pytest.importorskip("rosbags.highlevel")
    with rosbags.AnyReader([tmp_path / "bag"]) as r:
        n = sum(1 for _ in r.messages())
    assert n == len(written)
