"""The monitor node in the running system: speed ramps at 1 kHz through each failure mode;
`maglev run` fills failure_mode and failure_speed_kmh from it."""
import json
import subprocess

import pytest
import yaml

pytestmark = pytest.mark.ros


@pytest.fixture(scope="module")
def maglev_exe(install_dir):
    return str(install_dir / "maglev_sim" / "lib" / "maglev_sim" / "maglev")


def _run(maglev_exe, tmp_path, name, sc):
    f = tmp_path / f"{name}.yaml"
    f.write_text(yaml.safe_dump(sc))
    p = subprocess.run([maglev_exe, "run", str(f), "--out", str(tmp_path / name), "--json"],
                       capture_output=True, text=True, timeout=300)
    assert p.returncode == 0, p.stderr
    return json.loads(p.stdout)


@pytest.mark.parametrize("case,cl,cth,kp,kd,v0,v1,mode,v_pred", [
    ("dynamic: C_L 0.6, kp 1800, kd 200 (ERRATA 1 kHz: 468.3)", 0.6, 0.0, 1800, 200, 455, 485,
     "dynamic_instability", 468.3),
    ("static: C_L -0.6, kp 1400, kd 160 (Table 1: 757.0)", -0.6, 0.0, 1400, 160, 745, 775,
     "static_instability", 757.0),
    ("magnet lock: C_theta 1.2, kp 1800, kd 260 (ERRATA: 902.5)", 0.0, 1.2, 1800, 260, 890, 960,
     "magnet_lock", 902.5),
])
def test_monitor_flags_failure_on_ramp(maglev_exe, tmp_path, case, cl, cth, kp, kd, v0, v1, mode, v_pred):
    rate = 5.0
    sc = {"duration_s": (v1 - v0) / rate, "plant": {"model": "nonlinear", "stop_on_lock_s": 0.5},
          "speed": {"profile": "ramp", "from_kmh": v0, "to_kmh": v1, "rate_kmh_per_s": rate},
          "aero": {"cl": cl, "cth": cth}, "controller": {"type": "pd", "kp": kp, "kd": kd}}
    s = _run(maglev_exe, tmp_path, "ramp", sc)
    assert s["failure_mode"] == mode, (case, s["monitor"]["message"])
    assert s["failure_speed_kmh"] == pytest.approx(v_pred, rel=0.01), case
    assert s["predicted_mode"] == mode
    m = s["monitor"]
    assert m["gaps_received"] > 0.95 * s["steps"]          # it keeps up with the 1 kHz gaps
    assert m["gains"] == {"kp": kp, "kd": kd, "ki": 0.0}   # learned from the declarations
    if mode == "magnet_lock":
        # the nonlinear plant shows the lock physically: a gap at the mechanical stop
        assert s["observed"]["verdict"] == "magnet_lock"
        assert s["observed"]["onset_speed_kmh"] > v_pred
        assert s["plant_status"] == "stopped: magnet lock"
