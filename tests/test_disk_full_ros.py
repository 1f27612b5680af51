"""A full disk is a named error with a summary that says what was kept (issue 26, case 6).

``maglev run --out`` on a 2 MB tmpfs (the run writes about 0.5 MB/s of history and log): the run
stops when the disk is full, exits 2 naming ENOSPC, and its summary.json (written into room
reserved at the start) is valid JSON with what was kept; no node leaves a traceback, no result
file is left empty, and the history and the recording read up to their last flushed block and
chunk.
"""
import json
import subprocess

import pytest
import yaml

pytestmark = pytest.mark.ros


@pytest.fixture
def tiny_disk(tmp_path):
    d = tmp_path / "tiny"
    d.mkdir()
    r = subprocess.run(["mount", "-t", "tmpfs", "-o", "size=2m", "tmpfs", str(d)], capture_output=True, text=True)
    if r.returncode != 0:
        pytest.skip(f"a 2 MB tmpfs cannot be mounted here ({r.stderr.strip()}): needs root")
    try:
        yield d
    finally:
        subprocess.run(["umount", "-l", str(d)], capture_output=True)


def test_a_full_disk_is_a_named_error_with_a_summary(install_dir, tmp_path, tiny_disk):
    from maglev_log import mcap_log
    from maglev_sim.history import read_history
    maglev = str(install_dir / "maglev_bringup" / "lib" / "maglev_bringup" / "maglev")
    sc = {"duration_s": 60.0, "control_rate_hz": 1000, "record": True,
          "speed": {"profile": "ramp", "from_kmh": 380.0, "to_kmh": 440.0, "rate_kmh_per_s": 10.0},
          "aero": {"cl": 0.6, "cth": 0.0}, "controller": {"type": "pd", "kp": 1800, "kd": 200}}
    f = tmp_path / "s.yaml"
    f.write_text(yaml.safe_dump(sc))
    out = tiny_disk / "out"
    p = subprocess.run([maglev, "run", str(f), "--out", str(out), "--json"], capture_output=True, text=True,
                       timeout=600)
    assert p.returncode == 2, p.stdout + p.stderr
    assert "No space left on device" in p.stderr or "disk" in p.stderr, p.stderr
    assert "Traceback" not in p.stderr and "internal error" not in p.stderr, p.stderr
    s = json.loads((out / "summary.json").read_text())          # valid JSON, the run's (not the placeholder)
    assert s.get("status") != "running" and s["steps"] > 100 and s["steps"] < 60000, s
    assert s["error"] and s["kept"]["history_samples"] > 100, s
    assert s["recording_complete"] is False
    # and says why (the recorder's own write error when it hit the full disk first; a log not
    # closed, or topics short of what the plant published, when the plant's history did)
    why = s["recording_incomplete"]
    assert why and all(w.startswith(("write error: ", "the recorder did not close", "lost ", "short: "))
                       for w in why), why
    if s.get("recording_error"):
        assert why[0] == f"write error: {s['recording_error']}", why
    # the history: what was flushed, in order; what the summary says was kept
    arrays, meta = read_history(out / "plant_history.npz")
    assert len(arrays["t"]) == s["kept"]["history_samples"] and (arrays["t"][1:] > arrays["t"][:-1]).all()
    # the recording reads up to its last complete chunk
    reader = mcap_log.LogReader(out / "recording")
    n = sum(1 for _ in reader.messages(["/maglev/gaps"]))
    assert n > 100
    for name in ("plant.log", "recorder.log", "monitor.log", "aero.log"):
        log = out / name
        if log.exists():
            assert "Traceback" not in log.read_text(errors="replace"), name
    res = out / "monitor_result.json"
    assert not res.exists() or json.loads(res.read_text())             # never an empty or cut file
