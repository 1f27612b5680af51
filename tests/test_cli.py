"""The `maglev` command line, run as `ros2 run maglev_bringup maglev` would: the installed executable."""
import csv
import json
import subprocess
import sys

import pytest


@pytest.fixture(scope="module")
def maglev(install_dir):
    exe = install_dir / "maglev_bringup" / "lib" / "maglev_bringup" / "maglev"
    assert exe.is_file(), f"{exe} missing: run make setup"

    def run(*args, check=True):
        p = subprocess.run([str(exe), *args], capture_output=True, text=True, timeout=120)
        if check:
            assert p.returncode == 0, p.stderr
        return p
    return run


def test_critical_json(maglev):
    """Table 1, C_L=0.6 upward, kp 1800, kd 200: 518.9 km/h, dynamic."""
    out = json.loads(maglev("critical", "--cl", "0.6", "--cth", "0", "--kp", "1800", "--kd", "200",
                            "--json").stdout)
    assert out["critical_speed_kmh"] == pytest.approx(518.9, rel=1e-3)
    assert out["mode"] == "dynamic_instability"
    assert out["control_rate_hz"] is None


def test_critical_sampled_json_gives_continuous_beside(maglev):
    """ERRATA sampled table: 1 kHz -> 468.3 km/h; continuous 518.9 reported beside it."""
    out = json.loads(maglev("critical", "--cl", "0.6", "--kp", "1800", "--kd", "200",
                            "--control-rate", "1000", "--json").stdout)
    assert out["critical_speed_kmh"] == pytest.approx(468.3, rel=1e-3)
    assert out["continuous_critical_speed_kmh"] == pytest.approx(518.9, rel=1e-3)


def test_critical_text_and_magnet_lock(maglev):
    out = maglev("critical", "--cth", "1.2", "--kp", "1800", "--kd", "260").stdout
    assert "magnet lock" in out and "902.5" in out and "Eq. 14" in out


def test_tables_json(maglev):
    """Tables 1 and 2 as JSON: 96 entries; the visible entries match the paper."""
    rows = json.loads(maglev("tables", "--json").stdout)
    assert len(rows) == 96
    for r in rows:
        assert {"cl", "cth", "kp", "kd", "critical_speed_kmh", "mode"} <= r.keys()
    idx = {(r["cl"], r["cth"], r["kp"], r["kd"]): r for r in rows}
    assert idx[(0.6, 0.0, 1800, 200)]["critical_speed_kmh"] == pytest.approx(518.9, rel=1e-3)
    assert idx[(-0.6, 0.0, 1400, 160)]["critical_speed_kmh"] == pytest.approx(757.0, rel=1e-3)
    assert idx[(-0.6, 0.0, 1400, 160)]["mode"] == "static_instability"
    assert idx[(0.0, -1.0, 1800, 200)]["critical_speed_kmh"] == pytest.approx(760.7, rel=1e-3)
    assert idx[(0.0, 1.0, 1400, 160)]["critical_speed_kmh"] == pytest.approx(636.7, rel=1e-3)


def test_tables_text(maglev):
    out = maglev("tables").stdout
    assert "Table 1" in out and "Table 2" in out and "518.9" in out


def test_sweep_csv_and_plot(maglev, tmp_path):
    """Fig. 11-like sweep: kp 1400..1800 with C_L 0.6, kd 200 -> falling dynamic critical speed."""
    out, png = tmp_path / "s.csv", tmp_path / "s.png"
    maglev("sweep", "--param", "kp", "--values", "1400:1800:100", "--cl", "0.6", "--kd", "200",
           "--out", str(out), "--plot", str(png))
    rows = list(csv.DictReader(out.open()))
    assert [float(r["kp"]) for r in rows] == [1400, 1500, 1600, 1700, 1800]
    speeds = [float(r["critical_speed_kmh"]) for r in rows]
    assert all(b < a for a, b in zip(speeds, speeds[1:]))
    assert png.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n" and png.stat().st_size > 10000


def test_sweep_control_rate_json(maglev, tmp_path):
    out = tmp_path / "r.json"
    maglev("sweep", "--param", "control-rate", "--values", "500,1000,10000", "--cl", "0.6",
           "--out", str(out))
    rows = json.loads(out.read_text())
    got = [r["critical_speed_kmh"] for r in rows]
    assert got == pytest.approx([407.9, 468.3, 514.2], rel=1e-3)


def test_locus_csv_and_plots(maglev, tmp_path):
    """Fig. 2: the largest real part crosses zero between 510 and 530 km/h (C_L 0.6, kp 1800, kd 200)."""
    out = tmp_path / "l.csv"
    maglev("locus", "--speeds", "500:540:10", "--cl", "0.6", "--out", str(out),
           "--plot", str(tmp_path / "fig2.png"), "--kind", "max_real")
    rows = list(csv.DictReader(out.open()))
    by_speed = {}
    for r in rows:
        by_speed.setdefault(float(r["speed_kmh"]), []).append(float(r["real"]))
    assert max(by_speed[510.0]) < 0 < max(by_speed[530.0])
    maglev("locus", "--speeds", "0:800:20", "--cl", "0.6", "--plot", str(tmp_path / "loc.png"))
    assert (tmp_path / "fig2.png").stat().st_size > 10000 and (tmp_path / "loc.png").stat().st_size > 10000


def test_response_plot(maglev, tmp_path):
    png = tmp_path / "fig5b.png"
    out = maglev("response", "--speed", "630", "--cl", "0.6", "--kp", "1400", "--kd", "160",
                 "--duration", "20", "--dt", "0.005", "--plot", str(png)).stdout
    assert "growth rate +" in out
    assert png.stat().st_size > 10000


@pytest.mark.parametrize("args,needle", [
    (("critical", "--cl", "abc"), "--cl expects a number, got 'abc'"),
    (("critical", "--control-rate", "-5"), "--control-rate: expected a value in [1.0, 20000] Hz, got -5.0"),
    # outside the plant's range: refused, never a silently wrong number or an internal error
    (("critical", "--cl", "0.6", "--control-rate", "1e7"), "--control-rate: expected a value in [1.0, 20000] Hz"),
    (("critical", "--cl", "0.6", "--control-rate", "0.001"), "--control-rate: expected a value in [1.0, 20000] Hz"),
    (("critical", "--cl", "0.6", "--control-rate", "1000", "--delay-samples", "100000"),
     "--delay-samples: expected a value in [0, 100] samples, got 100000"),
    (("critical", "--control-rate", "1000", "--delay-samples", "1.5"), "--delay-samples: expected a whole number"),
    (("sweep", "--param", "control-rate", "--values", "100,1e9"), "--values: control_rate_hz: expected a value in"),
    (("critical", "--kp", "nan"), "--kp expects a finite number"),
    (("sweep", "--param", "kq", "--values", "1"), "invalid choice: 'kq'"),
    (("sweep", "--param", "kp", "--values", "1:0:1"), "need start <= stop"),
    (("locus", "--speeds", "0:10:1", "--out", "x.txt"), "expected a .csv or .json"),
    (("critical", "--params", "/nonexistent/v.yaml"), "/nonexistent/v.yaml: cannot read parameter file"),
    (("response", "--speed", "950", "--cth", "1.2"), "Eq. 14"),
    (("frobnicate",), "invalid choice: 'frobnicate'"),
])
def test_bad_arguments_one_line_error(maglev, tmp_path, args, needle):
    p = maglev(*args, check=False)
    assert p.returncode == 2
    assert needle in p.stderr
    assert "Traceback" not in p.stderr
    assert len(p.stderr.strip().splitlines()) == 1, p.stderr


def test_unexpected_error_is_no_usage_error(monkeypatch, capsys):
    """A bug is reported as an internal error (exit 1), with its traceback under --debug;
    bad input stays a one-line usage error (exit 2)."""
    from maglev_bringup import cli
    from maglev_core.analysis import search as stability

    def broken(*a, **k):
        raise ZeroDivisionError("a bug")
    monkeypatch.setattr(stability.CriticalSpeedSolver, "critical_speed", broken)
    assert cli.main(["critical", "--cl", "0.6"]) == 1
    err = capsys.readouterr().err
    assert "internal error: ZeroDivisionError: a bug" in err and "--debug" in err
    assert "Traceback" not in err
    assert cli.main(["--debug", "critical", "--cl", "0.6"]) == 1
    assert "Traceback" in capsys.readouterr().err
    assert cli.main(["critical", "--params", "/nonexistent/vehicle.yaml"]) == 2
    assert "/nonexistent/vehicle.yaml" in capsys.readouterr().err


def test_project_error_is_one_line_with_its_exit_code(monkeypatch, capsys):
    """Any MaglevError is bad input: ``maglev CMD: error: MESSAGE``, exit status exc.exit_code (2);
    a CliError is one too, printed bare."""
    from maglev_bringup import cli, cli_common, cli_history, cli_ride, cli_study
    from maglev_core.analysis import search as stability
    from maglev_core.errors import MaglevError

    class SomeProjectError(MaglevError):
        pass

    def bad_input(*a, **k):
        raise SomeProjectError("/x/y.yaml: key z: expected metres")
    monkeypatch.setattr(stability.CriticalSpeedSolver, "critical_speed", bad_input)
    assert cli.main(["critical", "--cl", "0.6"]) == MaglevError.exit_code == 2
    assert capsys.readouterr().err == "maglev critical: error: /x/y.yaml: key z: expected metres\n"
    assert issubclass(cli.CliError, MaglevError)
    assert cli.CliError is cli_common.CliError is cli_ride.CliError is cli_study.CliError is cli_history.CliError


def test_module_run_reports_an_extension_error_in_one_line(tmp_path):
    """Run as ``python -m maglev_bringup.cli`` (the ros2_ws/bin/maglev wrapper), an extension
    module's CliError is the one main catches: printed bare, one line, exit 2."""
    p = subprocess.run([sys.executable, "-m", "maglev_bringup.cli", "ride", "--lines", "0"],
                       capture_output=True, text=True, timeout=120, cwd=tmp_path)
    assert p.returncode == 2
    assert p.stderr == "maglev ride: --lines expects 1..100000, got 0\n"
