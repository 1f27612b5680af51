#!/usr/bin/env python3
"""Soak benchmark: resident memory of every node over a long run (issue 16).

Brings up the system ``ros2 launch maglev_bringup maglev.launch.py record:=true``
brings up (no scenario: the default parameter files, a run until stopped; the
recorder and the monitor on): the same executables with the same parameters
(``maglev_params.yaml`` for the plant, aero and monitor, ``controller_pd.yaml``
and ``frame`` for the four controllers, ``use_sim_time`` for all but the plant,
``output`` for the recorder). Two plant parameters differ from the launch
defaults: ``history_file`` is set (so the streamed history is exercised and
checked) and ``real_time_factor`` is 0 (the run is not bound to the wall clock;
the plant steps as fast as the loop answers).

Every ``--sample-period-s`` of wall time it reads each node's resident memory
(``VmRSS`` in ``/proc/PID/status``) and the plant's sim time (the rows its
history stream holds). Once the plant has simulated ``--sim-s`` seconds the
system is stopped as ``ros2 launch`` stops it on Ctrl-C (SIGINT, then SIGTERM).
Printed per node: RSS at the start (the first sample after ``--warmup-s`` of
sim time) and at the end (the last sample before the stop), and the growth per
hour of simulation and per hour of wall time (least-squares slope over the
samples after the warm-up). Target: under 10 MB per hour for every node.
Then the history file is checked: rows == the steps the plant published.

Usage (after ``source ros2_ws/activate.sh``)::

    python scripts/bench_soak.py                 # 10 min of sim at 1 kHz
    python scripts/bench_soak.py --sim-s 120 --json soak.json

``--json`` writes the figures (and every sample) for tests/test_soak.py.
"""
from __future__ import annotations

import argparse
import json
import os
import shutil
import sys
import tempfile
import time
from pathlib import Path

from maglev_bringup.runner import ProcessGroup, executable, ros_env
from maglev_sim.history import read_history, stream_path, stream_rows

TARGET_MB_PER_H = 10.0
#: node name -> (executable key, ROS node name) as the launch file starts them
NODES = {"plant": ("plant", "maglev_plant"), "aero": ("aero", "maglev_aero"),
         **{f"controller{j}": ("pd", f"maglev_pd_frame{j}") for j in range(1, 5)},
         "monitor": ("monitor", "maglev_monitor"), "recorder": ("recorder", "maglev_recorder")}


def config_dir() -> Path:
    """The installed ``share/maglev_bringup/config`` (what the launch file reads)."""
    try:
        from ament_index_python.packages import get_package_share_directory
        d = Path(get_package_share_directory("maglev_bringup")) / "config"
        if d.is_dir():
            return d
    except Exception:  # noqa: BLE001 - not in an ament environment
        pass
    return Path(__file__).resolve().parent.parent / "config"


def commands(out: Path, rate_hz: float) -> dict:
    """argv of each node: the launch file's parameters (see the module docstring)."""
    cfg = config_dir()
    params, ctl = str(cfg / "maglev_params.yaml"), str(cfg / "controller_pd.yaml")
    hist = out / "plant_history.npz"
    cmds = {}
    for name, (key, node) in NODES.items():
        args = ["--ros-args", "-r", f"__node:={node}"]
        if key == "plant":
            args += ["--params-file", params, "-p", f"history_file:={hist}", "-p", "real_time_factor:=0.0",
                     "-p", f"control_rate_hz:={rate_hz}"]
        elif key == "pd":
            args += ["--params-file", ctl, "-p", f"frame:={name[-1]}", "-p", "use_sim_time:=true"]
        elif key == "recorder":
            args += ["-p", f"output:={out / 'recording'}"]      # the launch file gives only this
        else:
            # the control rate is the plant's: the others learn it from its /maglev/loop
            args += ["--params-file", params, "-p", "use_sim_time:=true"]
        cmds[name] = executable(key) + args
    return cmds


def rss_kb(pid: int) -> int | None:
    """Resident set size (kB) of process ``pid`` from /proc, None if it is gone."""
    try:
        with open(f"/proc/{pid}/status") as f:
            for line in f:
                if line.startswith("VmRSS:"):
                    return int(line.split()[1])
    except OSError:
        return None
    return None


def slope(xs, ys):
    """Least-squares slope of ys over xs (None with fewer than 2 distinct xs)."""
    n = len(xs)
    if n < 2:
        return None
    mx, my = sum(xs) / n, sum(ys) / n
    sxx = sum((x - mx) ** 2 for x in xs)
    if sxx == 0:
        return None
    return sum((x - mx) * (y - my) for x, y in zip(xs, ys)) / sxx


class ClockReader:
    """Sim time from ``/clock`` (for a plant that streams no history: the code before
    issue 16, measured for comparison with ``--sim-source clock``)."""

    def __init__(self):
        import threading

        import rclpy
        from rclpy.qos import qos_profile_sensor_data
        from rosgraph_msgs.msg import Clock
        rclpy.init()
        self._rclpy = rclpy
        self.node = rclpy.create_node("maglev_soak_clock")
        self.sim_s = 0.0
        self.node.create_subscription(Clock, "/clock", self._on, qos_profile_sensor_data)
        self._t = threading.Thread(target=self._spin, daemon=True)
        self._t.start()

    def _on(self, m):
        self.sim_s = m.clock.sec + 1e-9 * m.clock.nanosec

    def _spin(self):
        try:
            self._rclpy.spin(self.node)
        except Exception:  # noqa: BLE001 - shutdown ends the thread
            pass

    def close(self):
        self._rclpy.try_shutdown()


def soak(sim_s: float, warmup_s: float, rate_hz: float, sample_period_s: float, out: Path,
         startup_timeout_s: float = 120.0, say=lambda *a: print(*a, flush=True),
         sim_source: str = "history") -> dict:
    out.mkdir(parents=True, exist_ok=True)
    hist = out / "plant_history.npz"
    for stale in (hist, stream_path(hist)):
        if stale.exists():
            stale.unlink()
    if (out / "recording").exists():
        shutil.rmtree(out / "recording")
    env = ros_env()
    group = ProcessGroup(env, out)
    cmds = commands(out, rate_hz)
    (out / "commands.json").write_text(json.dumps(cmds, indent=1))
    say(f"bench_soak: {len(cmds)} nodes, ROS_DOMAIN_ID={env['ROS_DOMAIN_ID']}, {sim_s:g} s of sim at "
        f"{rate_hz:g} Hz, warm-up {warmup_s:g} s, output {out}")
    samples = []        # (wall_s, sim_s, {node: rss_kb})
    failed = None
    t0 = time.monotonic()
    clock = ClockReader() if sim_source == "clock" else None
    try:
        for name, argv in cmds.items():
            group.start(name, argv)
        target_rows = int(round(sim_s * rate_hz))
        next_sample = time.monotonic()
        last_report = -1e9
        while True:
            dead = {n: p.returncode for n, p in group.procs.items() if p.poll() is not None}
            if dead:
                failed = f"nodes exited during the run: {dead}; see {out}/<node>.log"
                break
            rows = stream_rows(hist) if clock is None else int(round(clock.sim_s * rate_hz))
            now = time.monotonic()
            if rows == 0 and now - t0 > startup_timeout_s:
                failed = f"the plant wrote no history within {startup_timeout_s:g} s; see {out}/plant.log"
                break
            if now >= next_sample or rows >= target_rows:     # the end sample: at the target
                next_sample += sample_period_s
                samples.append((now - t0, rows / rate_hz,
                                {n: rss_kb(p.pid) for n, p in group.procs.items()}))
                if now - last_report >= 60.0:
                    last_report = now
                    s = samples[-1]
                    say(f"  wall {s[0]:7.1f} s  sim {s[1]:7.1f} s  RSS MB: "
                        + " ".join(f"{n}={v / 1024:.1f}" for n, v in s[2].items() if v))
            if rows >= target_rows:
                break
            time.sleep(min(0.5, sample_period_s))
    finally:
        t_stop = time.monotonic()
        group.stop(last=("recorder",))
        if clock is not None:
            clock.close()
    wall_stop_s = time.monotonic() - t_stop
    res = {"sim_s_target": sim_s, "warmup_s": warmup_s, "control_rate_hz": rate_hz,
           "sample_period_s": sample_period_s, "samples": samples, "error": failed,
           "stop_wall_s": wall_stop_s, "nodes": {}}
    after = [s for s in samples if s[1] >= warmup_s]
    if len(after) >= 2:
        first, last = after[0], after[-1]
        res["wall_s"] = last[0] - first[0]
        res["sim_s"] = last[1] - first[1]
        res["real_time_factor"] = res["sim_s"] / res["wall_s"] if res["wall_s"] > 0 else None
        for n in cmds:
            pts = [(s[0], s[1], s[2][n]) for s in after if s[2].get(n)]
            if len(pts) < 2:
                continue
            ws, ss, rs = zip(*pts)
            mb = [r / 1024 for r in rs]
            per_sim = slope([x / 3600 for x in ss], mb)
            per_wall = slope([x / 3600 for x in ws], mb)
            res["nodes"][n] = {"rss_start_mb": mb[0], "rss_end_mb": mb[-1], "rss_max_mb": max(mb),
                               "growth_mb_per_sim_h": per_sim, "growth_mb_per_wall_h": per_wall,
                               "growth_end_minus_start_mb": mb[-1] - mb[0]}
    # the history: complete up to the stop
    try:
        arrays, meta = read_history(hist)
        rows = len(arrays["t"])
        published = (meta.get("published") or {}).get("/clock")
        res["history"] = {"rows": rows, "published": published, "steps": meta.get("steps"),
                          "status": meta.get("status"), "complete": meta.get("history_complete"),
                          "rows_equal_published": published == rows,
                          "t_monotonic": bool(rows < 2 or (arrays["t"][1:] > arrays["t"][:-1]).all()),
                          "file_mb": hist.stat().st_size / 1e6 if hist.exists() else None,
                          "stream_left": stream_path(hist).exists()}
    except Exception as exc:  # noqa: BLE001 - reported, not raised: the figures above still count
        res["history"] = {"error": f"{type(exc).__name__}: {exc}"}
    bag = out / "recording"
    res["recording_mb"] = (sum(f.stat().st_size for f in bag.rglob("*") if f.is_file()) / 1e6
                           if bag.exists() else None)
    return res


def report(res: dict) -> str:
    lines = []
    if res.get("error"):
        lines.append(f"ERROR: {res['error']}")
    if "sim_s" in res:
        lines.append(f"measured over {res['sim_s']:.1f} s of sim in {res['wall_s']:.1f} s of wall time "
                     f"(real-time factor {res['real_time_factor']:.2f}), after {res['warmup_s']:g} s warm-up; "
                     f"{len(res['samples'])} samples")
    lines.append(f"{'node':<12} {'RSS start MB':>12} {'RSS end MB':>11} {'max MB':>8} "
                 f"{'MB/h (sim)':>11} {'MB/h (wall)':>12}")
    worst = 0.0
    for n, d in res["nodes"].items():
        gs, gw = d["growth_mb_per_sim_h"], d["growth_mb_per_wall_h"]
        worst = max(worst, gs or 0.0, gw or 0.0)
        lines.append(f"{n:<12} {d['rss_start_mb']:12.1f} {d['rss_end_mb']:11.1f} {d['rss_max_mb']:8.1f} "
                     f"{gs:+11.2f} {gw:+12.2f}")
    if res["nodes"]:
        lines.append(f"largest growth {worst:.2f} MB/h: "
                     + ("within" if worst < TARGET_MB_PER_H else "OVER") + f" the {TARGET_MB_PER_H:g} MB/h target")
    h = res.get("history", {})
    if "error" in h:
        lines.append(f"history: {h['error']}")
    else:
        lines.append(f"history: {h['rows']} rows, plant published {h['published']} steps "
                     f"({'complete' if h['rows_equal_published'] else 'INCOMPLETE'}), status {h['status']}, "
                     f"{h['file_mb']:.1f} MB; stopped in {res['stop_wall_s']:.1f} s")
    if res.get("recording_mb") is not None:
        lines.append(f"recording: {res['recording_mb']:.1f} MB")
    return "\n".join(lines)


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--sim-s", type=float, default=600.0, help="seconds of simulation (default 600)")
    ap.add_argument("--warmup-s", type=float, default=None,
                    help="sim seconds before the start sample (default: 10 %% of --sim-s, at least 20)")
    ap.add_argument("--rate-hz", type=float, default=1000.0)
    ap.add_argument("--sample-period-s", type=float, default=5.0, help="wall seconds between samples")
    ap.add_argument("--out", default=None, help="output directory (default: a temporary one, removed)")
    ap.add_argument("--keep", action="store_true", help="keep the output (recording, history)")
    ap.add_argument("--json", default=None, help="write the figures and samples here")
    ap.add_argument("--sim-source", choices=("history", "clock"), default="history",
                    help="where sim time is read: the plant's history stream (default) or /clock "
                         "(for a plant without the streamed history)")
    a = ap.parse_args(argv)
    warm = a.warmup_s if a.warmup_s is not None else max(20.0, 0.1 * a.sim_s)
    out = Path(a.out) if a.out else Path(tempfile.mkdtemp(prefix="maglev_soak_"))
    try:
        res = soak(a.sim_s + warm, warm, a.rate_hz, a.sample_period_s, out, sim_source=a.sim_source)
    finally:
        if not a.keep and a.out is None:
            shutil.rmtree(out, ignore_errors=True)
    print(report(res), flush=True)
    if a.json:
        Path(a.json).write_text(json.dumps(res, indent=1))
    if res.get("error"):
        return 1
    return 0


if __name__ == "__main__":
    sys.exit(main())
