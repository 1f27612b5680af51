"""maglev run's output folder: nothing that the run did not write is deleted (issue: nothing on
disk is lost). Tested on the function that prepares the folder, before any node starts."""
import json
import pytest

from maglev_bringup.runner import RUN_MARK, RunError, prepare_output


def test_an_existing_file_as_out_is_a_named_error(tmp_path):
    f = tmp_path / "out"
    f.write_text("mine")
    with pytest.raises(RunError, match="exists and is not a folder"):
        prepare_output(f, record=True)
    assert f.read_text() == "mine"


def test_a_users_recording_folder_is_never_deleted(tmp_path):
    rec = tmp_path / "out" / "recording"
    rec.mkdir(parents=True)
    (rec / "thesis.tex").write_text("years of work")
    (rec / "recording_0.mcap").write_bytes(b"old")
    for overwrite in (False, True):
        with pytest.raises(RunError, match=r"thesis\.tex.*nothing was deleted"):
            prepare_output(tmp_path / "out", record=True, overwrite=overwrite)
    assert (rec / "thesis.tex").read_text() == "years of work" and (rec / "recording_0.mcap").exists()


def test_run_files_of_something_else_need_overwrite(tmp_path):
    out = tmp_path / "out"
    out.mkdir()
    (out / "summary.json").write_text("{}")
    with pytest.raises(RunError, match="summary.json, not written by maglev run.*--overwrite"):
        prepare_output(out, record=False)
    assert (out / "summary.json").exists()
    removed = prepare_output(out, record=False, overwrite=True)
    assert [p.name for p in removed] == ["summary.json"]
    # the user's summary.json is gone; in its place the room the run's summary will be written into
    assert json.loads((out / "summary.json").read_text()) == {
        "status": "running", "note": "maglev run writes its summary here at the end"}
    assert (out / RUN_MARK).is_file()


def test_an_earlier_runs_files_are_replaced_and_the_folder_kept(tmp_path):
    """A second run into the same folder replaces the first run's files; the recording folder is
    emptied of its bag files, never removed (it may be a mount point); other files stay."""
    out = tmp_path / "out"
    prepare_output(out, record=True)
    rec = out / "recording"
    rec.mkdir()
    for n in ("recording_0.mcap", "metadata.yaml"):
        (rec / n).write_bytes(b"x")
    (out / "plant_history.npz").write_bytes(b"x")
    (out / "notes.txt").write_text("keep")
    removed = prepare_output(out, record=True)
    # (the first run's placeholder summary.json goes too)
    assert sorted(p.name for p in removed) == ["metadata.yaml", "plant_history.npz", "recording_0.mcap",
                                               "summary.json"]
    assert rec.is_dir() and not any(rec.iterdir())
    assert (out / "notes.txt").read_text() == "keep"


def test_analyze_into_an_existing_file_is_a_named_error(tmp_path):
    from maglev_log.mcap_log import LogError
    from maglev_log.report import analyze_log_file
    f = tmp_path / "report"
    f.write_text("mine")
    with pytest.raises(LogError, match="exists and is not a folder"):
        analyze_log_file(tmp_path / "none.mcap", f)
    assert f.read_text() == "mine"


def test_analyze_of_random_cdr_bytes_is_a_named_error(tmp_path):
    """A log whose gaps carry a real JointState schema and random CDR bytes: a named error (the
    count of malformed messages), never an internal IndexError."""
    import numpy as np
    from maglev_log import mcap_log
    from maglev_log.report import analyze_log_file
    rng = np.random.default_rng(7)
    w = mcap_log.BagWriter(str(tmp_path / "random"))
    g = w.add_topic("/maglev/gaps", "sensor_msgs/msg/JointState", [mcap_log.qos_profile("reliable", "volatile", 100)])
    for k in range(300):
        w.write(g, 10**9 + k * 10**6, bytes(rng.integers(0, 256, size=int(rng.integers(4, 400)), dtype=np.uint8)))
    w.close()
    with pytest.raises(mcap_log.LogError, match=r"none of the 300 /maglev/gaps messages parses .*\(300 malformed\)"):
        analyze_log_file(tmp_path / "random", tmp_path / "report", plots=False)


def test_an_incomplete_recording_says_why():
    """recording_shortfall: each reason the recording is not complete, naming the topic and the
    counts; none for a complete one (the voltages expected once per step the plant took)."""
    from maglev_bringup.runner import recording_shortfall
    ok = {"steps": 10, "published": {"/clock": 11, "/maglev/gaps": 11, "/maglev/currents": 11},
          "recorded": {"/clock": 11, "/maglev/gaps": 11, "/maglev/currents": 11,
                       **{f"/maglev/frame{j}/voltage": 10 for j in range(1, 5)}},
          "recording_closed": True, "recording_lost": {}}
    assert recording_shortfall(ok) == []
    bad = dict(ok, recorded=dict(ok["recorded"], **{"/maglev/frame3/voltage": 9, "/maglev/gaps": 10}),
               recording_closed=False, recording_lost={"/maglev/currents": 2},
               recording_error="rec.mcap: OSError: [Errno 28] No space left on device")
    why = recording_shortfall(bad)
    assert why[0] == "write error: rec.mcap: OSError: [Errno 28] No space left on device"
    assert why[1].startswith("the recorder did not close the log")
    assert why[2] == "lost 2 on /maglev/currents"
    assert why[3] == "short: /maglev/frame3/voltage 9 of 10, /maglev/gaps 10 of 11"


def test_the_loops_consumers_start_nicer_than_the_loop(tmp_path):
    """maglev run starts the monitor and live view CONSUMER_NICE (5) above its own niceness,
    every other node (the recorder too) at its own, and none nicer under SCHED_FIFO (the
    ProcessGroup's real start of a child that reports ``os.nice(0)``)."""
    import os
    import sys

    from maglev_bringup.runner import CONSUMER_NICE, ProcessGroup, consumer_nice
    assert CONSUMER_NICE == 5
    assert [consumer_nice(n) for n in ("monitor", "live_view")] == [5, 5]
    assert [consumer_nice(n) for n in ("plant", "aero", "controllers", "recorder")] == [0, 0, 0, 0]
    assert consumer_nice("monitor", rt=10) == 0
    group = ProcessGroup(dict(os.environ), tmp_path)
    mine = os.nice(0)
    for name in ("monitor", "aero"):
        group.start(name, [sys.executable, "-c", "import os; print(os.nice(0))"], 0, consumer_nice(name))
        assert group.procs[name].wait(timeout=30) == 0
    group.stop()                           # (both have ended: it closes their logs)
    got = {n: int((tmp_path / f"{n}.log").read_text()) for n in ("monitor", "aero")}
    assert got == {"monitor": min(mine + 5, 19), "aero": mine}, got
