"""``maglev run SCENARIO.yaml --out DIR``: the main job.

Starts aero, the four controller nodes (one ``controllers`` process hosting
``maglev_{law}_frame1..4``; none with ``controller.type: external``), the monitor,
the recorder and the plant as separate processes (the executables ``ros2 run`` would
pick), in the user's ROS domain (``ROS_DOMAIN_ID``, 0 when unset, or ``--domain-id``),
waits for the plant to finish the scenario, stops everything (SIGINT, then
SIGTERM/SIGKILL; also on Ctrl-C; children die with the runner), and writes
``DIR/summary.json``.
"""
from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np

from maglev_core import jsonio
from maglev_core.analysis.observe import judge_record
from maglev_core.model.params import load_vehicle_params
from maglev_bringup.scenario import Scenario, load_scenario, resolve_scenario_path
from maglev_sim.exit_status import EXIT_LOCKED as PLANT_EXIT_LOCKED
from maglev_sim.history import HistoryError, read_history, recover as recover_history
from maglev_interfaces import contract

from maglev_bringup.system import (EXECUTABLES, MODULES, RECORDER_STATS, RECORDING_DIR,  # noqa: F401
                                   composed_controllers, composed_loop, node_parameters, recording_paths,
                                   resolve_vehicle_file)
# the model's predictions of the run, and its output folder (importable from here as before)
from maglev_bringup.prediction import predict, predict_transient  # noqa: F401
from maglev_bringup.run_output import (RUN_FILES, RUN_MARK, SUMMARY_RESERVE_BYTES, RunError,  # noqa: F401
                                       prepare_output, reserve_summary, write_summary)
from maglev_bringup.node_env import (CONSUMER_NICE, CONSUMERS, FASTDDS_PROFILE,  # noqa: F401
                                     FASTDDS_PROFILE_VARS, consumer_nice, fastdds_profile)


def _installed_executable(pkg: str, exe: str):
    """``lib/<pkg>/<exe>`` of the install space through the ament index, or None (no index: a
    development tree; or not installed)."""
    try:
        from ament_index_python.packages import get_package_prefix
    except ImportError:
        return None
    try:
        path = Path(get_package_prefix(pkg)) / "lib" / pkg / exe
    except (KeyError, ValueError):       # PackageNotFoundError is a KeyError
        return None
    return path if path.is_file() and os.access(path, os.X_OK) else None



def executable(name: str) -> list:
    """Command line of a node executable, resolved like ``ros2 run`` (ament index)."""
    pkg, exe = EXECUTABLES[name]
    path = _installed_executable(pkg, exe)
    if path is not None:
        return [str(path)]
    mod, fn = MODULES[name]
    return [sys.executable, "-c", f"import sys; from {mod} import {fn} as m; sys.exit(m())"]


def ros_env(base=None, domain_id=None) -> dict:
    """The environment for the nodes: the user's ROS domain (``ROS_DOMAIN_ID`` as every ROS tool
    reads it, 0 when unset; ``domain_id`` overrides it), localhost discovery unless set, and the
    shipped Fast DDS profile unless the user names one (:func:`fastdds_profile`)."""
    env = dict(os.environ if base is None else base)
    env.setdefault("ROS_AUTOMATIC_DISCOVERY_RANGE", "LOCALHOST")
    if not any(env.get(v) for v in FASTDDS_PROFILE_VARS):
        profile = fastdds_profile(env)
        if profile is not None:
            env["FASTRTPS_DEFAULT_PROFILES_FILE"] = profile
    if domain_id is not None:
        if not (isinstance(domain_id, int) and 0 <= domain_id <= 232):
            raise RunError(f"--domain-id: expected 0..232, got {domain_id!r}")
        env["ROS_DOMAIN_ID"] = str(domain_id)
    env.setdefault("PYTHONUNBUFFERED", "1")
    env.setdefault("RCUTILS_COLORIZED_OUTPUT", "0")
    return env


def _preexec(rt_priority: int = 0, nice: int = 0):
    def setup():
        if nice:
            os.nice(nice)
        # the child gets SIGTERM if the runner dies (no orphans even on SIGKILL)
        try:
            import ctypes
            libc = ctypes.CDLL("libc.so.6", use_errno=True)
            libc.prctl(1, signal.SIGTERM)  # PR_SET_PDEATHSIG
        except (OSError, AttributeError) as exc:   # not Linux/glibc: no death signal
            os.write(2, f"maglev run: no parent-death signal for this node ({exc})\n".encode())
        os.setpgrp()
        if rt_priority > 0:
            try:
                os.sched_setscheduler(0, os.SCHED_FIFO, os.sched_param(rt_priority))
            except (PermissionError, OSError):
                pass  # not permitted here: normal scheduling (reported in the summary)
    return setup


def realtime_available(priority: int) -> bool:
    """Whether this process may give its children SCHED_FIFO ``priority``."""
    if priority <= 0:
        return False
    try:
        lo, hi = os.sched_get_priority_min(os.SCHED_FIFO), os.sched_get_priority_max(os.SCHED_FIFO)
        if not lo <= priority <= hi:
            return False
        pid = os.fork()
        if pid == 0:  # try in a throw-away child, never in the runner itself
            try:
                os.sched_setscheduler(0, os.SCHED_FIFO, os.sched_param(priority))
                os._exit(0)
            except BaseException:  # noqa: BLE001
                os._exit(1)
        _, status = os.waitpid(pid, 0)
        return os.waitstatus_to_exitcode(status) == 0
    except (AttributeError, OSError):
        return False


def _ros_args(node_name, params: dict, out: Path, file_name=None) -> list:
    """``--ros-args`` naming the node and loading its parameters from a file in ``out``;
    ``node_name`` None: ``params`` maps several node names (one process) to their parameters."""
    from maglev_bringup.system import params_file_text
    f = out / f"{node_name or file_name}.params.yaml"
    f.write_text(params_file_text({node_name: params} if node_name else params))
    remap = ["-r", f"__node:={node_name}"] if node_name else []
    return ["--ros-args", *remap, "--params-file", str(f)]


def node_commands(sc: Scenario, out: Path, vehicle_file: str, run_id: str = "") -> dict:
    """The processes of a scenario: name -> argv (the recorder first, the plant last); the four
    controller nodes share one process: the plant's (``loop``, ``controller.process:
    with_plant``, the default) or their own (``controllers``)."""
    table = composed_controllers(node_parameters(sc, vehicle_file, out, run_id=run_id))
    if getattr(sc, "controller_process", "with_plant") == "with_plant":
        table = composed_loop(table)
    return {name: executable(key) + _ros_args(node_name, params, out, file_name=name)
            for name, (key, node_name, params) in table.items()}


class ProcessGroup:
    """Child processes that are always stopped together."""

    def __init__(self, env, log_dir: Path):
        self.env = env
        self.log_dir = log_dir
        self.procs = {}
        self._logs = []

    def start(self, name, argv, rt_priority: int = 0, nice: int = 0):
        log = open(self.log_dir / f"{name}.log", "w")
        self._logs.append(log)
        self.procs[name] = subprocess.Popen(argv, env=self.env, stdout=log, stderr=subprocess.STDOUT,
                                            stdin=subprocess.DEVNULL, preexec_fn=_preexec(rt_priority, nice))

    def stop(self, grace_s: float = 5.0, last=()):
        """SIGINT, then SIGTERM and SIGKILL to what is left; the processes named in
        ``last`` (the recorder) only once the others have gone."""
        first = [n for n in self.procs if n not in last]
        self._stop(first, grace_s)
        self._stop([n for n in self.procs if n in last], grace_s + 5.0)
        for log in self._logs:
            log.close()

    def _stop(self, names, grace_s):
        alive = {n: p for n, p in self.procs.items() if n in names and p.poll() is None}
        for p in alive.values():
            _signal(p, signal.SIGINT)
        deadline = time.monotonic() + grace_s
        for sig in (signal.SIGTERM, signal.SIGKILL):
            while time.monotonic() < deadline and any(p.poll() is None for p in alive.values()):
                time.sleep(0.05)
            for p in alive.values():
                if p.poll() is None:
                    _signal(p, sig)
            deadline = time.monotonic() + 2.0
        for p in alive.values():
            try:
                p.wait(timeout=2.0)
            except subprocess.TimeoutExpired:
                pass


def _signal(p, sig):
    try:
        os.killpg(p.pid, sig)
    except (ProcessLookupError, PermissionError):
        try:
            p.send_signal(sig)
        except ProcessLookupError:
            pass


def run_scenario(scenario_path, out_dir, quiet=False, domain_id=None, overwrite=False,
                 live=None) -> dict:
    """Run a scenario over ROS; ``live``: the live view's parameters (``{"port": 8765}``,
    overriding the scenario's ``live`` section; None: the scenario's)."""
    scenario_path = resolve_scenario_path(scenario_path)     # as given, else the shipped one
    sc = load_scenario(scenario_path)
    if live is not None:
        from dataclasses import replace
        sc = replace(sc, live={**(sc.live or {}), **live})
    out = Path(out_dir)
    prepare_output(out, sc.record, overwrite)
    vehicle_file = resolve_vehicle_file(sc, scenario_path)
    params = load_vehicle_params(vehicle_file or None)
    prediction = run_prediction(sc, params)
    env = ros_env(domain_id=domain_id)
    group = ProcessGroup(env, out)
    from maglev_interfaces.identity import new_run_id
    run_id = new_run_id()        # every node of this run follows this identity only
    cmds = node_commands(sc, out, vehicle_file, run_id)
    (out / "commands.json").write_text(json.dumps(cmds, indent=1))
    say = (lambda *a: None) if quiet else (lambda *a: print(*a, flush=True))
    domain = env.get("ROS_DOMAIN_ID") or "0"
    say(f"maglev run: {sc.source} -> {out}  (ROS_DOMAIN_ID={domain}, "
        f"ROS_AUTOMATIC_DISCOVERY_RANGE={env['ROS_AUTOMATIC_DISCOVERY_RANGE']})")
    t_start = time.monotonic()
    interrupted = False
    plant_code = None
    run_error = None
    rt = sc.realtime_priority if realtime_available(sc.realtime_priority) else 0
    if sc.realtime_priority and not rt:
        say(f"maglev run: SCHED_FIFO {sc.realtime_priority} not permitted here; normal scheduling")
    try:
        for name, argv in cmds.items():
            if name != "plant":
                # SCHED_FIFO when permitted: the lock-step loop (plant and controllers) and,
                # one priority lower, the recorder, whose DDS receive threads must drain the
                # transport while the loop runs (at normal priority it lost 16-27 % of a 24 s
                # run; at the loop's priority it slowed the loop to a real-time factor of
                # 0.83-0.91). Aero and the monitor stay at normal priority: with aero real-time
                # too, the monitor (normal priority) was starved often enough that its reliable
                # speed reader stalled until a DDS heartbeat and it labelled failures late
                prio = rt if name.startswith("controller") else 0
                if name == "recorder" and rt > 1:
                    prio = rt - 1      # below the loop: it runs in the loop's idle time
                # at normal scheduling the consumers yield to the loop (CONSUMER_NICE)
                group.start(name, argv, prio, consumer_nice(name, rt))
        if sc.live is not None:
            from maglev_monitor.live_view_params import LIVE_VIEW
            host = sc.live.get("host", LIVE_VIEW["host"].default)
            port = sc.live.get("port", LIVE_VIEW["port"].default)
            say(f"maglev run: live view for Foxglove at ws://{host}:{port}"
                + (" (a free port: see live_view.log)" if not port else ""))
        if "recorder" in cmds:
            # controllers in the plant's process: they start with it, and the plant waits for the
            # recorder's match of their voltage publishers itself (readiness by participant name)
            if sc.controller_type == "external":
                ctl = []
            elif "controllers" in cmds:
                ctl = [(i, j) for i in contract.cars_of(sc.n_cars) for j in range(1, 5)
                       if j not in sc.external_frames]
            else:
                ctl = None
            # the frames left to an outside controller (it answers from step 0): their voltages
            # too, or the recorder may match that writer after its first answers
            outside = ([] if sc.controller_type == "external" else
                       [(i, j) for i in contract.cars_of(sc.n_cars) for j in sc.external_frames])
            _wait_for_recorder(out, ctl, group, sc, outside=outside)
        group.start("plant", cmds["plant"], rt)
        plant = group.procs["plant"]
        limit = 120.0 + 20.0 * sc.duration_s
        while plant.poll() is None:
            time.sleep(0.1)
            for name, p in group.procs.items():
                if name != "plant" and p.poll() is not None and p.returncode not in (0, None):
                    how = (f"was killed by signal {-p.returncode}" if p.returncode < 0
                           else f"exited with status {p.returncode}")
                    raise RunError(f"{name} {how} while the plant was running"
                                   + (" (the recording ends at its last flushed chunk)" if name == "recorder"
                                      else "") + f"; see {out / (name + '.log')}")
            if time.monotonic() - t_start > limit:
                raise RunError(f"plant did not finish within {limit:.0f} s wall time")
        plant_code = plant.returncode
        # the plant waited for the monitor's and the recorder's acknowledgement of its last step
    except KeyboardInterrupt:
        interrupted = True
        say("maglev run: interrupted, stopping nodes")
    except RunError as exc:
        run_error = exc
    finally:
        group.stop(last=("recorder",))
    wall_total = time.monotonic() - t_start
    summary, write_error = finish_summary(sc, params, out, prediction, wall_total, interrupted,
                                          plant_code, env, rt, run_error)
    run_error = run_error or write_error
    if run_error is not None:
        raise run_error
    # a stop on magnet lock (the plant's exit 6) is the run's outcome, in the summary: not an error
    if plant_code not in (0, None, PLANT_EXIT_LOCKED) and not interrupted:
        err = summary.get("error") or f"plant exited with status {plant_code}"
        raise RunError(f"{err}; see {out / 'plant.log'}")
    return summary


def run_prediction(sc, params) -> dict:
    """The model's prediction of the loop the scenario runs; None values when a frame is driven
    by a controller of your own (its law is not known here: the monitor predicts from its
    declaration once it is in)."""
    if sc.controller_type != "external" and not sc.external_frames:
        return predict(sc, params)
    return {"predicted_critical_speed_kmh": None, "predicted_mode": None,
            "predicted_continuous_critical_speed_kmh": None, "predicted_continuous_mode": None}


def finish_summary(sc, params, out: Path, prediction, wall_total, interrupted, plant_code, env,
                   rt: int = 0, run_error=None):
    """``summary.json`` of a run in ``out`` (:func:`summarize`, the environment it ran in, its
    error), written; ``(summary, RunError or None)``. Shared by ``maglev run`` and the launch
    file (its plant's exit)."""
    summary = summarize(sc, params, out, prediction, wall_total, interrupted, plant_code)
    domain = env.get("ROS_DOMAIN_ID") or "0"
    summary["realtime_priority"] = rt
    summary["consumer_nice"] = consumer_nice("monitor", rt)
    summary["ros_domain_id"] = int(domain) if str(domain).isdigit() else domain
    summary["ros_automatic_discovery_range"] = env.get("ROS_AUTOMATIC_DISCOVERY_RANGE")
    summary["fastdds_profile"] = next((env[v] for v in FASTDDS_PROFILE_VARS if env.get(v)), None)
    if run_error is not None:
        summary["error"] = str(run_error)
    try:
        write_summary(out / "summary.json", jsonio.dumps(summary, indent=1))
    except RunError as exc:
        summary["error"] = f"{summary.get('error') or ''}; {exc}".lstrip("; ")
        return summary, exc
    return summary, None


def summarize(sc, params, out, prediction, wall_total, interrupted, plant_code) -> dict:
    hist = out / "plant_history.npz"
    summary = {"scenario": sc.source, "name": sc.extra.get("name"), "steps": 0, "sim_time_s": 0.0,
               "wall_time_s": None, "real_time_factor": None, "wall_time_total_s": wall_total,
               "loop_cpu_s": None, "loop_cpu_per_step_ms": None,
               "control_rate_hz": sc.control_rate_hz, "plant_model": sc.plant_model,
               "plant_mode": sc.plant_mode, "controller": sc.controller_type,
               "gains": {"kp": sc.kp, "kd": sc.kd, "ki": sc.ki}, "cl": sc.cl, "cth": sc.cth,
               "n_cars": sc.n_cars,
               "cars": None if sc.cars is None else [{"cl": a, "cth": b} for a, b in sc.cars],
               "frame_gains": None if sc.frame_gains is None else [list(g) for g in sc.frame_gains],
               "delay_samples": sc.delay_samples,
               "speed": sc.speed.to_dict(), **prediction,
               "observed": {"verdict": None, "growth_rate_per_s": None, "frequency_hz": None},
               "failure_mode": None, "failure_speed_kmh": None, "mcap": None, "recorded": None,
               "interrupted": interrupted, "plant_exit_code": plant_code}
    if sc.record:
        summary.update(_recording_summary(out))
    if getattr(sc, "live", None) is not None:
        summary["live_view"] = _live_view_summary(out)
    if not hist.exists():
        # a killed plant leaves its stream (plant_history.npz.part): the .npz up to its last flush
        # (on a full disk the .npz cannot be made: the stream is read as it is)
        try:
            recover_history(hist)
        except HistoryError as exc:
            summary["history_note"] = f"the history stays a stream: {exc}"
    if not hist.exists() and not (out / (hist.name + ".part")).exists():
        summary["error"] = "the plant wrote no history"
        return summary
    mon = out / "monitor_result.json"
    if mon.exists():
        try:
            m = json.loads(mon.read_text())
        except ValueError:
            m = None
        if m:
            summary["monitor"] = m
            # what the monitor found faulty: part, kind, estimate, detection time (sim s)
            summary["faults"] = m.get("faults", [])
            summary["failure_mode"] = m.get("first_failure_mode")
            summary["failure_speed_kmh"] = m.get("first_failure_speed_kmh")
            summary["failure_time_s"] = m.get("first_failure_time_s")
            summary["failure_source"] = m.get("first_failure_source")
            if sc.n_cars > 1:
                summary["failure_car"] = m.get("first_failure_car")
    arrays, meta = read_history(hist)
    t, gaps, speed = arrays["t"], arrays["gaps"], arrays["speed"]
    summary["history_complete"] = meta.get("history_complete", True)
    summary.update(steps=meta["steps"], sim_time_s=meta["sim_time_s"], wall_time_s=meta["wall_time_s"],
                   real_time_factor=(meta["sim_time_s"] / meta["wall_time_s"]
                                     if meta["wall_time_s"] else None),
                   loop_cpu_s=meta.get("loop_cpu_s"),
                   loop_cpu_per_step_ms=(1e3 * meta["loop_cpu_s"] / meta["steps"]
                                         if meta.get("loop_cpu_s") is not None and meta["steps"] else None),
                   plant_status=meta["status"], rejected_messages=meta["rejected"],
                   run_id=meta.get("run_id"), ignored_messages=meta.get("ignored", {}),
                   neighbours=meta.get("neighbours", {}),
                   frame_drivers=meta.get("frame_drivers", {}), handovers=meta.get("handovers", []),
                   faults_injected=meta.get("faults_injected", []), open_coils=meta.get("open_coils", []),
                   republished_steps=meta.get("republished_steps"),
                   published=meta.get("published"),
                   real_time_factor_target=meta.get("real_time_factor_target"),
                   delay_samples=meta.get("delay_samples", 0), ack_from=meta.get("ack_from"),
                   ack_wait_s=meta.get("ack_wait_s"), ack_waits=meta.get("ack_waits"),
                   pace_lag_max_s=meta.get("pace_lag_max_s"), pace_late_steps=meta.get("pace_late_steps"),
                   final_ack_wait_s=meta.get("final_ack_wait_s"),
                   controller_process=(getattr(sc, "controller_process", None)
                                       if sc.controller_type != "external" else None),
                   error=meta.get("error"))
    if plant_code == 5 and not summary["history_complete"]:
        # the plant stopped on a full disk: it could not close its history; its log names why
        summary["plant_status"] = "stopped: history write failed"
        why = [ln for ln in _read_lines(out / "plant.log") if "history_file:" in ln]
        summary["error"] = (why[-1].split("]: ", 1)[-1] if why else
                            "the plant could not write its history (a full disk?); see plant.log")
    if plant_code == 5 or summary.get("recording_error"):
        summary["kept"] = {"history_samples": int(len(t)),
                           "history_to_s": float(t[-1]) if len(t) else None,
                           "recording": summary.get("mcap"), "recording_error": summary.get("recording_error")}
    if sc.record and summary.get("recorded") is not None:
        why = recording_shortfall(summary)
        summary["recording_complete"] = not why
        if why:
            summary["recording_incomplete"] = why
    if len(t) > 1:
        # the one rule of maglev run, maglev analyze and the monitor (maglev_core.analysis.observe)
        v = judge_record(t, gaps, params.delta0, sc.speed.profile != "constant", names=meta["names"])
        obs = v.to_dict()
        if v.onset_time_s is not None:
            i = int(np.searchsorted(t, v.onset_time_s))
            obs["onset_speed_kmh"] = float(speed[min(i, len(speed) - 1)] * 3.6)
        obs["final_speed_kmh"] = float(speed[-1] * 3.6)
        obs["max_gap_deviation_m"] = float(np.max(np.abs(gaps - params.delta0)))
        summary["observed"] = obs
        from maglev_core.analysis.event import gap_transient
        summary["transient"] = gap_transient(t, gaps, meta["names"], params.min_allowed_gap,
                                             meta.get("limits_reached", []))
    return summary


def _recording_summary(out: Path) -> dict:
    """``mcap`` (path of the log), ``recorded`` (messages per topic) from the recorder."""
    bag, mcap_file = recording_paths(out)
    res = {"mcap": str(mcap_file) if mcap_file.exists() else None}
    if bag.is_dir():
        from maglev_log.mcap_log import LogError
        from maglev_log.mcap_reader import resolve_log_paths
        try:
            # a bag split by size or duration: every file, in order (maglev analyze reads the directory)
            res["mcap_files"] = [str(f) for f in resolve_log_paths(bag)]
        except LogError:
            res["mcap_files"] = []
    stats = out / RECORDER_STATS
    if stats.exists():
        try:
            st = json.loads(stats.read_text())
        except ValueError:
            st = {}
        res["recorded"] = {k: v["count"] for k, v in st.get("topics", {}).items()}
        res["recording_closed"] = bool(st.get("closed"))
        res["recorded_messages"] = st.get("message_count")
        res["recording_lost"] = st.get("lost", {})
        res["recording_ignored"] = st.get("ignored", {})
        res["recording_error"] = st.get("write_error")
        res["recording_not_written"] = st.get("not_written", 0)
    return res


def _live_view_summary(out: Path) -> dict | None:
    """What the live view served (its stats file): url, messages per topic, viewers seen and
    each viewer's overflows (messages dropped for it), missed and ignored counts."""
    from maglev_bringup.system import LIVE_VIEW_STATS
    try:
        return json.loads((out / LIVE_VIEW_STATS).read_text())
    except (OSError, ValueError):
        return None


def _wait_for_recorder(out: Path, controllers, group, sc, timeout_s=None, outside=()):
    """Before the plant starts: wait until the recorder has matched the publishers that are
    up already (aero, speed, each controller's voltage and gains), so the log misses no step
    (the plant itself waits for the recorder's subscriptions of /clock, gaps, currents).
    ``controllers``: the (car, frame) of each controller node of their own process (car 0: the
    lone car), [] for external ones, None for controllers in the plant's process (the plant waits
    for the recorder's match of their voltages; their gains are latched, so a late match still
    records them). ``outside``: the (car, frame) of frames left to an outside controller beside
    ours (``controller.external_frames``): their voltages too (an outside writer the recorder
    matched after its first answers left them out of the log: ``recording_complete`` false)."""
    cars = contract.cars_of(sc.n_cars)
    need = [contract.car_topic(contract.AERO, i) for i in cars] + [contract.SPEED]
    for i, j in controllers or ():
        need += [contract.car_topic(contract.voltage_topic(j), i), contract.car_topic(contract.gains_topic(j), i)]
    if controllers is None:  # co-hosted by the plant: it waits for these matches itself
        pass
    elif not controllers:    # external controllers: their voltages at least (gains are optional)
        need += [contract.car_topic(contract.voltage_topic(j), i) for i in cars
                 for j in range(1, contract.N_FRAMES + 1)]
    need += [contract.car_topic(contract.voltage_topic(j), i) for i, j in outside
             if contract.car_topic(contract.voltage_topic(j), i) not in need]
    stats = out / RECORDER_STATS
    deadline = time.monotonic() + (timeout_s or sc.startup_timeout_s)
    missing = need
    while time.monotonic() < deadline:
        rec = group.procs.get("recorder")
        if rec is not None and rec.poll() is not None:
            raise RunError(f"recorder exited with status {rec.returncode}; see {out / 'recorder.log'}")
        try:
            pubs = json.loads(stats.read_text()).get("publishers", {})
        except (OSError, ValueError):
            pubs = {}
        missing = [t for t in need if not (pubs.get(t) or 0) >= 1]
        if not missing:
            time.sleep(0.3)    # the publishers' side of the match completes just after
            return
        time.sleep(0.05)
    raise RunError(f"the recorder did not match publishers of {', '.join(missing)} within "
                   f"{timeout_s or sc.startup_timeout_s:g} s; see {out / 'recorder.log'}")


def _read_lines(path: Path) -> list:
    try:
        return path.read_text(errors="replace").splitlines()
    except OSError:
        return []


def recording_complete(summary: dict) -> dict:
    """``{topic: (recorded, at least expected)}``: /clock, gaps and currents as the plant
    published them, and each frame's voltages once per step the plant took (a re-published step
    may be answered twice; the step published last may have no answer of a frame: a run stopped
    waiting for it)."""
    rec, pub = summary.get("recorded") or {}, dict(summary.get("published") or {})
    steps = summary.get("steps", pub.get(contract.CLOCK, 0))
    for car in contract.cars_of(summary.get("n_cars") or 1):
        for j in range(1, contract.N_FRAMES + 1):
            pub[contract.car_topic(contract.voltage_topic(j), car)] = steps
    return {t: (rec.get(t, 0), n) for t, n in pub.items()}


def recording_shortfall(summary: dict) -> list:
    """Why a recording is not complete, one sentence per reason ([] when it is): the writer's
    error, a log not closed, messages lost (a gap in a publisher's sequence numbers), or a topic
    with fewer messages than the plant published (or, of the voltages, steps it took)."""
    why = []
    if summary.get("recording_error"):
        why.append(f"write error: {summary['recording_error']}")
    if not summary.get("recording_closed"):
        why.append("the recorder did not close the log (see recorder.log)")
    lost = {t: n for t, n in (summary.get("recording_lost") or {}).items() if n}
    if lost:
        why.append("lost " + ", ".join(f"{n} on {t}" for t, n in sorted(lost.items())))
    short = {t: (r, p) for t, (r, p) in recording_complete(summary).items() if r < p}
    if short:
        why.append("short: " + ", ".join(f"{t} {r} of {p}" for t, (r, p) in sorted(short.items())))
    return why


def format_summary(s: dict) -> str:
    def f(v, fmt="{:.1f}"):
        return "-" if v is None else fmt.format(v)
    o = s["observed"]
    lines = [f"scenario {s['scenario']}",
             f"  plant {s['plant_model']} ({s['plant_mode']}), {s['controller']} kp={s['gains']['kp']:g} "
             f"kd={s['gains']['kd']:g} ki={s['gains']['ki']:g}, C_L={s['cl']:g}, C_theta={s['cth']:g}, "
             f"{s['control_rate_hz']:g} Hz",
             f"  {s['steps']} steps, {f(s['sim_time_s'], '{:.2f}')} s sim in {f(s['wall_time_s'], '{:.2f}')} s "
             f"wall: real-time factor {f(s['real_time_factor'], '{:.2f}')}",
             f"  predicted: {f(s['predicted_critical_speed_kmh'])} km/h ({s['predicted_mode']}) at "
             f"{s['control_rate_hz']:g} Hz; continuous {f(s['predicted_continuous_critical_speed_kmh'])} km/h",
             f"  observed: {o.get('verdict')} (growth {f(o.get('growth_rate_per_s'), '{:+.4f}')} 1/s, "
             f"{f(o.get('frequency_hz'), '{:.2f}')} Hz)"
             + (f", final speed {o['final_speed_kmh']:.1f} km/h" if o.get("final_speed_kmh") is not None else "")]
    tr = s.get("transient")
    if tr:
        pt = s.get("predicted_transient") or {}
        lines.append(f"  smallest gap: {tr['min_gap_mm']:.3f} mm at {tr['worst_magnet_name']}, "
                     f"t = {tr['t_min_gap_s']:.3f} s: {tr['verdict'].replace('_', ' ')} (allowed "
                     f"{tr['min_allowed_gap_mm']:g} mm)"
                     + (f"; predicted {pt['min_gap_mm']:.3f} mm" if "min_gap_mm" in pt else ""))
    if s.get("failure_mode"):
        lines.append(f"  monitor: {s['failure_mode']} at {f(s['failure_speed_kmh'])} km/h")
    if s.get("predicted_note"):
        lines.append(f"  note: {s['predicted_note']}")
    if s.get("faults_injected"):
        lines.append("  faults injected: " + "; ".join(f"{x['type']} of {x['target']} at {x['applied_t_s']:g} s"
                                                     for x in s["faults_injected"]))
    for x in s.get("faults") or []:
        est = "" if x["estimate"] is None else f", estimate {x['estimate'] * 1e3:+.3f} mm"
        lines.append(f"  fault found: {x['kind'].replace('_', ' ')} of {x['part']} at "
                     f"t = {x['detected_t_s']:.3f} s{est}")
    rej = s.get("rejected_messages") or {}
    if rej:
        lines.append(f"  rejected messages: {json.dumps(rej)}")
    if s.get("ignored_messages"):
        lines.append(f"  ignored (another run's): {json.dumps(s['ignored_messages'])}")
    if s.get("neighbours"):
        lines.append("  other publishers on this run's topics: " + "; ".join(
            f"{t}: {', '.join(n)}" for t, n in s["neighbours"].items()))
    if s.get("mcap"):
        n = s.get("recorded_messages")
        lines.append(f"  recorded: {s['mcap']} ({n} messages on {len(s.get('recorded') or {})} topics)")
    if s.get("recording_incomplete"):
        lines.append("  recording incomplete: " + "; ".join(s["recording_incomplete"]))
    if s.get("error"):
        lines.append(f"  error: {s['error']}")
    return "\n".join(lines)
