"""Unsteady aerodynamic events over ROS 2 (maglev run): the aero node publishes the events'
increments stamped in sim time, the plant adds them to the load, the monitor reports the smallest
measured gap and flags a gap-margin violation, maglev run and maglev analyze report it.

Against the core: the shipped scenario (a passing train at 400 km/h, C_L 0.6) records the
smallest gap the core's nonlinear event response predicts at the same control rate (1 kHz) and
load rate, within 1 % (the issue's tolerance; the two integrate the same plant with the same
laws, so they agree far closer)."""
import json
import subprocess
from pathlib import Path

import pytest
import yaml

from maglev_core.analysis.event import event_response
from maglev_core.model import Gains, load_vehicle_params
from maglev_core.model.events import event_from_dict

pytestmark = pytest.mark.ros

SCENARIO = Path(__file__).resolve().parents[1] / "config" / "scenarios" / "passing_train_400.yaml"


@pytest.fixture(scope="module")
def maglev_exe(install_dir):
    return str(install_dir / "maglev_bringup" / "lib" / "maglev_bringup" / "maglev")


def _run(maglev_exe, scenario_file, out):
    p = subprocess.run([maglev_exe, "run", str(scenario_file), "--out", str(out), "--json"],
                       capture_output=True, text=True, timeout=300)
    assert p.returncode == 0, p.stderr + p.stdout
    return json.loads(p.stdout)


def _analyze(maglev_exe, out):
    p = subprocess.run([maglev_exe, "analyze", str(out / "recording"), "--out", str(out / "report"),
                        "--no-plots", "--quiet", "--json"], capture_output=True, text=True, timeout=300)
    assert p.returncode == 0, p.stderr + p.stdout
    return json.loads(p.stdout)


def test_passing_train_run_records_the_cores_smallest_gap(maglev_exe, tmp_path):
    sc = yaml.safe_load(SCENARIO.read_text())
    P = load_vehicle_params()
    events = [event_from_dict(e) for e in sc["aero"]["events"]]
    core = event_response(P, sc["speed"]["kmh"], sc["aero"]["cl"], sc["aero"]["cth"],
                          Gains(sc["controller"]["kp"], sc["controller"]["kd"]), events,
                          control_rate_hz=sc["control_rate_hz"], plant="nonlinear",
                          duration_s=sc["duration_s"], load_rate_hz=sc["aero"]["publish_rate_hz"])
    s = _run(maglev_exe, SCENARIO, tmp_path / "run")
    assert s["steps"] == 3000 and s["plant_status"] == "finished"
    assert s["recording_complete"], (s.get("recording_incomplete"), s.get("final_ack_wait_s"),
                                     (tmp_path / "run" / "recorder.log").read_text()[-3000:])
    assert not s["rejected_messages"]
    tr = s["transient"]
    want = 1e3 * core.min_gap_m
    assert want < 1e3 * P.delta0 - 2.0                     # a real transient: more than 2 mm
    assert tr["min_gap_mm"] == pytest.approx(want, rel=0.01)
    assert tr["worst_magnet"] == core.worst_magnet
    assert tr["t_min_gap_s"] == pytest.approx(core.t_min_gap_s, abs=2e-3)
    assert tr["verdict"] == core.verdict == "clear"
    assert s["predicted_transient"]["min_gap_mm"] == pytest.approx(want, rel=1e-9)
    assert s["observed"]["verdict"] == "stable"            # the ring decays: not an instability
    # the monitor measured the same smallest gap, and the log says it too
    assert s["monitor"]["min_gap_mm"] == pytest.approx(tr["min_gap_mm"], rel=1e-12)
    assert s["monitor"]["transient_verdict"] == "clear" and not s["monitor"]["gap_margin_violated"]
    rep = _analyze(maglev_exe, tmp_path / "run")
    assert rep["transient"]["min_gap_mm"] == pytest.approx(tr["min_gap_mm"], rel=1e-12)
    assert rep["transient"]["worst_magnet_name"] == tr["worst_magnet_name"]
    assert s["recorded"].get("/maglev/aero_event", 0) >= 3000


def test_a_larger_pulse_violates_the_gap_margin_and_the_monitor_flags_it(maglev_exe, tmp_path):
    """The same pulse x 1.5: the smallest gap goes below the vehicle file's 4 mm; the run, the
    monitor (ERROR on /diagnostics: a transient verdict, not an instability) and the log say
    margin violated, the measured stability verdict stays stable."""
    sc = yaml.safe_load(SCENARIO.read_text())
    sc["aero"]["events"] = [{"shape": "one_minus_cos", "dcl": 0.3, "dcth": 0.45, "tau": 0.1, "t0": 0.5}]
    sc["duration_s"] = 2.0
    f = tmp_path / "big.yaml"
    f.write_text(yaml.safe_dump(sc))
    s = _run(maglev_exe, f, tmp_path / "big")
    P = load_vehicle_params()
    assert s["transient"]["verdict"] == "margin_violated"
    assert 0.0 < s["transient"]["min_gap_mm"] < 1e3 * P.min_allowed_gap
    assert s["predicted_transient"]["verdict"] == "margin_violated"
    assert s["monitor"]["transient_verdict"] == "margin_violated" and s["monitor"]["gap_margin_violated"]
    assert s["observed"]["verdict"] == "stable"
    from maglev_log.log_data import load_logs
    data = load_logs(tmp_path / "big" / "recording")[0]
    last = [m for m in data.monitor if m[3].get("transient_verdict") == "margin_violated"]
    assert last, "no monitor diagnostics with the margin violation in the log"
    _, level, msg, _ = last[-1]
    assert level == 2 and "gap margin violated" in msg     # DiagnosticStatus.ERROR


def test_a_known_event_is_fed_forward_by_the_controller_nodes(maglev_exe, tmp_path):
    """known: true: the aero node publishes the known increments on /maglev/aero_known, the frame
    nodes feed them forward (their known_events), and the run records the core's nonlinear
    response with the feedforward (1 %): the gaps move by under 2 % of the unknown pulse's."""
    sc = yaml.safe_load(SCENARIO.read_text())
    sc["aero"]["events"] = [{"preset": "passing_train", "t0": 0.5, "known": True}]
    sc["duration_s"] = 1.5
    f = tmp_path / "known.yaml"
    f.write_text(yaml.safe_dump(sc))
    s = _run(maglev_exe, f, tmp_path / "known")
    P = load_vehicle_params()
    ev = [event_from_dict(e) for e in sc["aero"]["events"]]
    kw = dict(control_rate_hz=1000.0, plant="nonlinear", duration_s=1.5, load_rate_hz=1000.0)
    core = event_response(P, 400.0, 0.6, 0.0, Gains(1800, 200), ev, **kw)
    dev = 1e3 * P.delta0 - s["transient"]["min_gap_mm"]
    assert dev == pytest.approx(1e3 * (P.delta0 - core.min_gap_m), rel=0.01)
    unknown = event_response(P, 400.0, 0.6, 0.0, Gains(1800, 200),
                             [event_from_dict({**sc["aero"]["events"][0], "known": False})], **kw)
    assert 0 < dev < 0.02 * 1e3 * (P.delta0 - unknown.min_gap_m)
    assert s["recorded"].get("/maglev/aero_known", 0) >= 1500 and not s["rejected_messages"]


def test_a_trains_event_acts_on_its_own_car(maglev_exe, tmp_path):
    """A train: the pulse on car 3 goes out on /maglev/car3/aero_event (every car's increments
    are published, the others' zero) and car 3 has the smallest gap."""
    sc = {"duration_s": 1.5, "control_rate_hz": 1000, "plant": {"model": "nonlinear"},
          "speed": {"profile": "constant", "kmh": 400.0},
          "aero": {"events": [{"preset": "passing_train", "t0": 0.5, "car": 3}]},
          "controller": {"type": "pd", "kp": 1800.0, "kd": 200.0}, "disturbance": {"dz_m": 0.0},
          "train": {"cars": [{"cl": 0.6, "cth": 1.0}, {"cl": 0.1, "cth": 0.035}, {"cl": 0.35, "cth": 0.78}]},
          "record": True}
    f = tmp_path / "train.yaml"
    f.write_text(yaml.safe_dump(sc))
    s = _run(maglev_exe, f, tmp_path / "train")
    assert s["transient"]["worst_car"] == 3 and s["transient"]["worst_magnet_name"].startswith("car3/")
    assert s["recording_complete"] and not s["rejected_messages"]
    for i in (1, 2, 3):
        assert s["recorded"][f"/maglev/car{i}/aero_event"] >= 150      # 100 Hz over 1.5 s
    quiet = dict(sc, aero={})
    f.write_text(yaml.safe_dump(quiet))
    q = _run(maglev_exe, f, tmp_path / "quiet")
    assert q["transient"]["min_gap_mm"] > s["transient"]["min_gap_mm"] + 1.0   # the pulse did it
    assert "/maglev/car3/aero_event" not in q["recorded"]
