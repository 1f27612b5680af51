#!/usr/bin/env python3
"""Benchmark of the live view (issue 23, part 1). Prints, in one run, the real-time factor of
the same ``maglev run`` (constant 400 km/h, C_L 0.6, PD 1800/200, 1 kHz, recorder and monitor
on, unpaced: the plant runs as fast as the loop lets it) four ways:

1. without the live view;
2. with the live view and no viewer;
3. with the live view and one viewer reading every channel (Foxglove's own client,
   tests/foxglove/live_client.mjs);
4. with the live view and that viewer stalled (SIGSTOP once subscribed), plus the overflows
   counted for it.

Each is repeated ``--repeats`` times (median and spread printed): this 2-core machine is noisy.
The ROS domain is ``ROS_DOMAIN_ID`` (default 97), discovery on this machine only.

    python scripts/bench_live_view.py [--duration 8] [--repeats 3]
"""
from __future__ import annotations

import argparse
import json
import os
import shutil
import signal
import socket
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import yaml

ROOT = Path(__file__).resolve().parents[1]
CLIENT = ROOT / "tests" / "foxglove" / "live_client.mjs"


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def _maglev() -> str:
    exe = ROOT / "ros2_ws" / "install" / "maglev_bringup" / "lib" / "maglev_bringup" / "maglev"
    return str(exe) if exe.exists() else "maglev"


def one_run(tmp: Path, duration: float, mode: str) -> dict:
    sc = {"duration_s": duration, "control_rate_hz": 1000, "record": True,
          "plant": {"model": "nonlinear", "real_time_factor": 0.0},
          "speed": {"profile": "constant", "kmh": 400}, "aero": {"cl": 0.6, "cth": 0.0},
          "controller": {"type": "pd", "kp": 1800, "kd": 200}}
    f = tmp / f"{mode}.yaml"
    f.write_text(yaml.safe_dump(sc))
    out = tmp / f"{mode}_{time.monotonic_ns()}"
    args = [_maglev(), "run", str(f), "--out", str(out), "--json"]
    port = None
    if mode != "no live view":
        port = _free_port()
        args += ["--live", str(port)]
    run = subprocess.Popen(args, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    viewer = None
    if mode in ("one viewer", "stalled viewer"):
        err = tmp / "viewer.err"
        viewer = subprocess.Popen([shutil.which("node"), str(CLIENT), f"ws://127.0.0.1:{port}"],
                                  stdout=subprocess.DEVNULL, stderr=open(err, "w"))
        if mode == "stalled viewer":
            t0 = time.monotonic()
            while time.monotonic() - t0 < 60 and not any(
                    w.isdigit() and int(w) >= 20 for w in err.read_text().split()[1::2]):
                time.sleep(0.05)
            os.kill(viewer.pid, signal.SIGSTOP)
    stdout, stderr = run.communicate(timeout=600)
    if viewer is not None:
        os.kill(viewer.pid, signal.SIGCONT)
        viewer.kill()
        viewer.wait()
    if run.returncode != 0:
        raise SystemExit(f"maglev run failed ({mode}): {stderr[-2000:]}")
    s = json.loads(stdout)
    lv = s.get("live_view") or {}
    return {"rtf": s["real_time_factor"], "complete": s.get("recording_complete"),
            "overflows": sum((lv.get("viewer_overflows") or {}).values()), "missed": sum((lv.get("missed") or {}).values())}


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--duration", type=float, default=8.0, help="sim seconds per run (default 8)")
    ap.add_argument("--repeats", type=int, default=3, help="runs per way (default 3)")
    args = ap.parse_args(argv)
    os.environ.setdefault("ROS_DOMAIN_ID", "97")
    os.environ["ROS_AUTOMATIC_DISCOVERY_RANGE"] = "LOCALHOST"
    print(f"live view benchmark: {args.duration:g} s at 1 kHz per run, unpaced, recorder and monitor on, "
          f"{args.repeats} runs each; load average {os.getloadavg()[0]:.2f}; "
          f"ROS_DOMAIN_ID={os.environ['ROS_DOMAIN_ID']}", flush=True)
    with tempfile.TemporaryDirectory(prefix="bench_live_") as d:
        tmp = Path(d)
        base = None
        for mode in ("no live view", "live view, no viewer", "one viewer", "stalled viewer"):
            rs = [one_run(tmp, args.duration, mode) for _ in range(args.repeats)]
            rtf = [r["rtf"] for r in rs]
            med = statistics.median(rtf)
            base = base or med
            print(f"  {mode:22s} real-time factor {med:.3f} (min {min(rtf):.3f}, max {max(rtf):.3f}), "
                  f"{med / base:.2f} x the run without; recording complete {all(r['complete'] for r in rs)}; "
                  f"viewer overflows {[r['overflows'] for r in rs]}, missed {[r['missed'] for r in rs]}",
                  flush=True)


if __name__ == "__main__":
    sys.exit(main())
