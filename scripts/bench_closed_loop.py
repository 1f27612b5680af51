#!/usr/bin/env python3
"""Benchmark of the closed loop over ROS 2 at normal scheduling priority (issue 10, item 6).

Prints, for the default demo (config/scenarios/demo_ramp_dynamic.yaml: nonlinear plant,
1 kHz, lock-step, recorder and monitor on, the four controllers in one process):
* the real-time factor paced (target >= 1.0 on this 2-core machine);
* the real-time factor unpaced (plant.real_time_factor: 0; target >= 1.5);
* for comparison, unpaced with the four controllers in a process of their own
  (``controller.process: own``; the default hosts them in the plant's process) and the ratio;
* beside them, the raw rclpy ping-pong rate between two processes measured in the same run
  (scripts/bench_pingpong.py: the shipped wait-set path), the ceiling of any lock-step loop
  on this host right now.

With ``--train``: the same, paced and unpaced, for the paper's three-car train
(config/scenarios/train3_ramp.yaml: one plant for the train, 12 controllers in its process,
aero per car, recorder and monitor of every car; issue 21 target: paced >= 1.0), beside the
one-car figures of the same run.

Every process runs without real-time privileges: the runs are started through
``setpriv --bounding-set -sys_nice --inh-caps -sys_nice`` (what a non-root user gets; even a
root shell then cannot use SCHED_FIFO), and the scenario's ``plant.realtime_priority`` is 0.
The summary line of each run says whether the recording was complete (recorded = published)
and how long the loop waited for the recorder's and monitor's acknowledgements.

Run after ``source ros2_ws/activate.sh`` (or via ``make bench``):

    python scripts/bench_closed_loop.py               # the 24 s demo, paced and unpaced
    python scripts/bench_closed_loop.py --duration 8  # shorter
    python scripts/bench_closed_loop.py --runs 3      # figures over three runs each
    python scripts/bench_closed_loop.py --duration 8 --train --no-own   # one car and the train

Sets ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST unless set and uses ROS_DOMAIN_ID as set (0 when
unset). Figures depend on what else runs on the host: say so when you quote them.
"""
import argparse
import json
import os
import shutil
import subprocess
import sys
import tempfile
from pathlib import Path

import yaml

HERE = Path(__file__).resolve().parent
ROOT = HERE.parent


def _no_rt_prefix():
    """argv prefix that drops CAP_SYS_NICE (normal scheduling only), when setpriv exists."""
    exe = shutil.which("setpriv")
    return [exe, "--bounding-set", "-sys_nice", "--inh-caps", "-sys_nice"] if exe else []


def _maglev():
    exe = shutil.which("maglev")
    return [exe] if exe else [sys.executable, "-m", "maglev_bringup.cli"]


def _run(scenario: dict, out: Path) -> dict:
    f = out.with_suffix(".yaml")
    f.write_text(yaml.safe_dump(scenario))
    p = subprocess.run(_no_rt_prefix() + _maglev() + ["run", str(f), "--out", str(out), "--json"],
                       capture_output=True, text=True, timeout=1200)
    if p.returncode != 0:
        raise SystemExit(f"maglev run failed: {p.stderr.strip()}")
    return json.loads(p.stdout)


def _pingpong(seconds: float) -> str:
    p = subprocess.run(_no_rt_prefix() + [sys.executable, str(HERE / "bench_pingpong.py"), "--seconds",
                                          str(seconds)], capture_output=True, text=True, timeout=300)
    return "  " + (p.stdout.strip() or p.stderr.strip()[-300:])


def _line(name, s):
    rec = "complete" if s.get("recording_complete") else f"INCOMPLETE (lost {s.get('recording_lost')})"
    pace = ""
    if s.get("real_time_factor_target"):
        pace = (f"; paced: at most {1e3 * (s.get('pace_lag_max_s') or 0):.1f} ms behind schedule, "
                f"{s.get('pace_late_steps') or 0} steps more than a period late")
    cpu = s.get("loop_cpu_per_step_ms")
    return (f"  {name:13s} RTF {s['real_time_factor']:.4f}  ({s['steps']} steps, wall {s['wall_time_s']:.2f} s; "
            f"loop thread {'?' if cpu is None else f'{1e3 * cpu:.0f}'} us CPU/step; "
            f"controllers {'in the plant process' if s.get('controller_process') == 'with_plant' else 'own process'}"
            f"{pace}; recording {rec}; waited {s.get('ack_wait_s') or 0:.2f} s for acknowledgements; "
            f"stall re-publishes {s.get('republished_steps')}; SCHED_FIFO "
            f"{'on' if s.get('realtime_priority') else 'off'})")


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--duration", type=float, default=None, help="sim seconds (default: the demo's 24 s)")
    ap.add_argument("--runs", type=int, default=1, help="runs of each (paced, unpaced)")
    ap.add_argument("--pingpong-s", type=float, default=3.0, help="seconds of ping-pong")
    ap.add_argument("--no-own", action="store_true",
                    help="skip the comparison run with the controllers in a process of their own")
    ap.add_argument("--train", action="store_true",
                    help="also the three-car train (config/scenarios/train3_ramp.yaml), paced and unpaced")
    args = ap.parse_args(argv)
    os.environ.setdefault("ROS_AUTOMATIC_DISCOVERY_RANGE", "LOCALHOST")
    base = yaml.safe_load((ROOT / "config" / "scenarios" / "demo_ramp_dynamic.yaml").read_text())
    base["record"] = True
    base.setdefault("monitor", {})["enabled"] = True
    base["plant"] = {**base.get("plant", {}), "realtime_priority": 0}
    if args.duration:
        base["duration_s"] = args.duration
    print(f"closed loop at normal priority (no CAP_SYS_NICE: {'yes' if _no_rt_prefix() else 'setpriv missing'}), "
          f"{os.cpu_count()} CPUs, ROS_DOMAIN_ID={os.environ.get('ROS_DOMAIN_ID', '0 (unset)')}; default demo "
          f"{base['duration_s']:g} s sim, recorder and monitor on", flush=True)
    figures = {"paced": [], "unpaced": [], "own": [], "train paced": [], "train unpaced": []}
    train = yaml.safe_load((ROOT / "config" / "scenarios" / "train3_ramp.yaml").read_text())
    train["plant"] = {**train.get("plant", {}), "realtime_priority": 0}
    if args.duration:
        train["duration_s"] = args.duration
    with tempfile.TemporaryDirectory(prefix="maglev_bench_") as tmp:
        tmp = Path(tmp)
        for i in range(args.runs):
            runs = [("paced", 1.0, "with_plant"), ("unpaced", 0.0, "with_plant")]
            if not args.no_own:
                runs.append(("own", 0.0, "own"))
            if args.train:
                runs += [("train paced", 1.0, "with_plant"), ("train unpaced", 0.0, "with_plant")]
            for name, rtf, where in runs:
                sc0 = train if name.startswith("train") else base
                sc = dict(sc0, plant={**sc0["plant"], "real_time_factor": rtf},
                          controller={**sc0.get("controller", {}), "process": where})
                s = _run(sc, tmp / f"{name}{i}")
                figures[name].append(s["real_time_factor"])
                print(_line(name, s), flush=True)
    print("raw rclpy ping-pong between two processes (same run, normal priority):", flush=True)
    print(_pingpong(args.pingpong_s))
    for name, target in (("paced", 1.0), ("unpaced", 1.5), ("train paced", 1.0), ("train unpaced", None)):
        v = figures[name]
        if not v:
            continue
        if target is None:
            print(f"{name}: real-time factor {min(v):.4f}..{max(v):.4f} over {len(v)} run(s)  [reported]")
            continue
        print(f"{name}: real-time factor {min(v):.4f}..{max(v):.4f} over {len(v)} run(s)  [target >= {target}]")
    if figures["own"]:
        a, b = sorted(figures["unpaced"]), sorted(figures["own"])
        med = lambda v: v[len(v) // 2]  # noqa: E731
        print(f"unpaced with the controllers in their own process (controller.process: own): "
              f"{min(b):.4f}..{max(b):.4f}; with them in the plant's process the loop is "
              f"{med(a) / med(b):.2f}x as fast (medians)")


if __name__ == "__main__":
    main()
