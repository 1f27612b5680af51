"""Runs that last on disk (docs/long_runs.md): the recorder splits its bag by duration as
``ros2 bag record --max-bag-duration`` does and the plant rotates its history the same way; the
whole split bag is read by maglev analyze, by the replay node and by rosbags, every file alone too,
and the rotated history reads back as one."""
import json
import subprocess
from pathlib import Path

import numpy as np
import pytest
import yaml

from maglev_log import mcap_log
from maglev_sim.history import read_history

pytestmark = pytest.mark.ros


def _exe(install_dir, pkg, name):
    return str(install_dir / pkg / "lib" / pkg / name)


def test_split_bag_and_rotated_history(install_dir, tmp_path):
    sc = {"duration_s": 5.0, "control_rate_hz": 1000,
          "plant": {"model": "nonlinear", "history_max_duration_s": 2.0},
          "speed": {"profile": "constant", "kmh": 300.0}, "aero": {"cl": 0.6, "cth": 0.0},
          "controller": {"type": "pd", "kp": 1800.0, "kd": 200.0}, "disturbance": {"frame": 1, "dz_m": 1e-4},
          "record": {"max_bag_duration_s": 2.0}}
    f = tmp_path / "split.yaml"
    f.write_text(yaml.safe_dump(sc))
    out = tmp_path / "run"
    p = subprocess.run([_exe(install_dir, "maglev_bringup", "maglev"), "run", str(f), "--out", str(out), "--json"],
                       capture_output=True, text=True, timeout=300)
    assert p.returncode == 0, p.stderr + p.stdout
    s = json.loads(p.stdout)
    assert s["plant_status"] == "finished" and s["recording_complete"], s.get("recording_incomplete")
    bag = out / "recording"
    files = [Path(x) for x in s["mcap_files"]]
    assert len(files) >= 3 and [x.name for x in files] == [f"recording_{i}.mcap" for i in range(len(files))]
    meta = yaml.safe_load((bag / "metadata.yaml").read_text())["rosbag2_bagfile_information"]
    assert meta["relative_file_paths"] == [x.name for x in files]
    assert meta["message_count"] == sum(x["message_count"] for x in meta["files"]) == s["recorded_messages"]
    # every file alone (its own channels) and the bag whole: the recorder's counts
    alone = {}
    for x in files:
        r = mcap_log.LogReader(x)
        assert sum(1 for _ in r.messages()) > 0 and r.damaged is None and not r.truncated
        for t, n in r.counts.items():
            alone[t] = alone.get(t, 0) + n
    assert alone == s["recorded"]
    from rosbags.highlevel import AnyReader
    from rosbags.typesys import Stores, get_typestore
    with AnyReader([bag], default_typestore=get_typestore(Stores.ROS2_JAZZY)) as rb:
        assert {c.topic: c.msgcount for c in rb.connections if c.msgcount} == {
            t: n for t, n in s["recorded"].items() if n}
    # the rotated history: segments of 2 s, read back as one, equal to the recording's gaps
    h, hm = read_history(out / "plant_history.npz")
    assert hm["segments"] == ["plant_history_0.npz", "plant_history_1.npz", "plant_history_2.npz"]
    assert len(h["t"]) == 5001
    from maglev_log.log_data import load_log
    log = load_log(bag)
    assert np.array_equal(log.t, h["t"]) and np.array_equal(log.gaps, h["gaps"])
    # maglev analyze of the directory
    a = subprocess.run([_exe(install_dir, "maglev_bringup", "maglev"), "analyze", str(bag), "--out",
                        str(tmp_path / "rep"), "--no-plots", "--quiet", "--json"], capture_output=True, text=True,
                       timeout=300)
    assert a.returncode == 0, a.stderr
    rep = json.loads(a.stdout)
    assert rep["samples"] == 5001 and rep["counts"] == s["recorded"]
    # the replay node of the directory: every message of the bag, across its files
    rp = subprocess.run([_exe(install_dir, "maglev_monitor", "replay"), "--ros-args", "-p", f"input:={bag}",
                         "-p", "start_delay_s:=0.0", "-p", "clock_rate_hz:=0.0", "-p", "rate:=50.0"],
                        capture_output=True, text=True, timeout=120)
    assert rp.returncode == 0, rp.stderr
    n = meta["message_count"]
    assert f"finished: {n} of {n} messages" in rp.stdout, rp.stdout
