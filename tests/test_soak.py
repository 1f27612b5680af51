"""Short soak of the default launch (issue 16): the plant's memory stays bounded.

Runs ``scripts/bench_soak.py`` for 40 s of simulation at 1 kHz after 5 s of warm-up
(on this 2-core host the whole launched system runs at a real-time factor of 0.13 to 0.35
unpaced, as loaded as the shared host is, so that is 2 to 6 minutes of launch): the system ``ros2 launch maglev_bringup maglev.launch.py record:=true``
starts (recorder and monitor on), with a history file. Before issue 16 the plant kept
every sample in memory, 50 doubles a step: its RSS grew 0.4 MB per second of simulation
(~1.4 GB per hour, 16 MB over these 40 s; the issue's measured 80.8 MB -> 100.7 MB over 50 s). The bound here,
50 MB per hour of simulation, is under a thirtieth of that; the benchmark's 10-minute
run reports every node against the issue's 10 MB/h target.
"""
import json
import os
import subprocess
import sys
from pathlib import Path

import pytest

pytestmark = pytest.mark.ros

BENCH = Path(__file__).resolve().parent.parent / "scripts" / "bench_soak.py"
PLANT_BOUND_MB_PER_H = 50.0
OLD_GROWTH_MB_PER_H = 0.4 * 3600      # issue 16: 0.4 MB per second of simulation


def test_plant_memory_is_bounded_and_history_complete(tmp_path):
    out, js = tmp_path / "soak", tmp_path / "soak.json"
    p = subprocess.run([sys.executable, str(BENCH), "--sim-s", "40", "--warmup-s", "5",
                        "--sample-period-s", "2", "--out", str(out), "--json", str(js)],
                       env=dict(os.environ), capture_output=True, text=True)
    assert p.returncode == 0, p.stdout[-3000:] + p.stderr[-3000:]
    res = json.loads(js.read_text())
    assert res["error"] is None
    assert res["sim_s"] >= 38.0, res["sim_s"]           # the 40 s were measured
    plant = res["nodes"]["plant"]
    assert PLANT_BOUND_MB_PER_H < OLD_GROWTH_MB_PER_H / 25
    assert plant["growth_mb_per_sim_h"] < PLANT_BOUND_MB_PER_H, p.stdout
    # every node was sampled all along (none died, the recorder and monitor ran)
    assert set(res["nodes"]) == {"plant", "aero", "controller1", "controller2", "controller3",
                                 "controller4", "monitor", "recorder"}
    # the history file is complete: one row per published step, in time order, closed
    h = res["history"]
    assert "error" not in h, h
    assert h["rows_equal_published"] and h["rows"] >= 45_000, h
    assert h["complete"] is True and h["t_monotonic"] and not h["stream_left"], h
