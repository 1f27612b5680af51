"""``maglev analyze FILE.mcap --out DIR``: read a log, judge it, write the report.

Writes ``DIR/report.json``, ``DIR/report.md`` and the plots ``gaps.png``,
``currents.png`` (4 x 4 time histories, one per magnet, like Figs. 3, 5, 6
and 10), ``speed_aero.png`` and, when the monitor's eigenvalues were
recorded, ``eigenvalues.png``.
"""
from __future__ import annotations

import sys
import time
from pathlib import Path

from maglev_core.files import output_folder
from maglev_core.plot import figures as plotting
from maglev_core.analysis.records import TrainLogReport, analyze
from maglev_core.model.params import load_vehicle_params
from maglev_log.log_data import load_logs
from maglev_log.mcap_log import LogError


def progress_printer(stream=sys.stderr, min_interval_s=0.5):
    """A progress callback that prints ``reading NAME: 42 %`` at most every 0.5 s."""
    last = [0.0]

    def show(done, total):
        now = time.monotonic()
        if done < total and now - last[0] < min_interval_s:
            return
        last[0] = now
        stream.write(f"\rreading log: {100 * done / max(total, 1):3.0f} %")
        if done >= total:
            stream.write("\n")
        stream.flush()
    return show


def analyze_log_file(path, out_dir, vehicle_file=None, plots=True, progress=None, window_s=None,
                     namespace=None, car=None):
    """Analyse one log; returns ``(report, {name: path of each file written})``. A train's log:
    car ``car`` (a :class:`LogReport`), or every car (a :class:`TrainLogReport`; plots
    ``car{i}_gaps.png``...)."""
    out = output_folder(out_dir, LogError)     # first: a long analysis does not end on a bad folder
    params = load_vehicle_params(vehicle_file)
    datas = load_logs(path, progress=progress, namespace=namespace, cars=None if car is None else [car])
    from maglev_core.ride.quality import point_positions
    reps = [analyze(d, params.delta0, window_s=window_s, ride_points=point_positions(params),
                    min_allowed_gap_m=params.min_allowed_gap) for d in datas]
    from maglev_core.analysis.fault_isolation import faults_in_log
    for d, r in zip(datas, reps):
        if hasattr(r, "faults"):
            r.faults, r.fault_detection = faults_in_log(d, params)
    files = {}
    train = car is None and datas[0].car
    if plots:
        for d, r in zip(datas, reps):
            files.update(write_plots(d, r, out, params.delta0, prefix=f"car{d.car}_" if train else ""))
    rep = TrainLogReport(reps[0].log, [(d.car, r) for d, r in zip(datas, reps)]) if train else reps[0]
    (out / "report.json").write_text(rep.to_json())
    (out / "report.md").write_text(rep.to_markdown([Path(p).name for p in files.values()]))
    files["json"] = str(out / "report.json")
    files["markdown"] = str(out / "report.md")
    return rep, files


def write_plots(data, rep, out: Path, nominal_gap_m: float, prefix: str = "") -> dict:
    """The PNG plots of a log (file names after ``prefix``: a car's ``car2_``); returns
    {name: path}."""
    files = {}
    mode = rep.failure_mode.replace("_", " ")
    head = f"{Path(data.path).name}" + (f" car {data.car}" if data.car else "") + f": {mode}"
    fig = plotting.plot_log_magnets(data.t, data.gaps, data.names, "gap δ − δ₀ (mm)",
                                    f"{head} — gap fluctuation per magnet", scale=1e3,
                                    offset=nominal_gap_m, onset_s=rep.onset_time_s)
    plotting.save_figure(fig, out / f"{prefix}gaps.png")
    files[prefix + "gaps"] = str(out / f"{prefix}gaps.png")
    if len(data.t_currents):
        fig = plotting.plot_log_magnets(data.t_currents, data.currents, data.names, "coil current (A)",
                                        f"{head} — coil current per magnet", onset_s=rep.onset_time_s)
        plotting.save_figure(fig, out / f"{prefix}currents.png")
        files[prefix + "currents"] = str(out / f"{prefix}currents.png")
    fig = plotting.plot_log_speed_aero(data.t_speed, data.speed_mps, data.t_aero, data.lift_n,
                                       data.moment_nm, f"{head} — speed and aerodynamic load")
    plotting.save_figure(fig, out / f"{prefix}speed_aero.png")
    files[prefix + "speed_aero"] = str(out / f"{prefix}speed_aero.png")
    if data.eigenvalues:
        fig = plotting.plot_log_eigenvalues(data.t_eig, data.eigenvalues,
                                            title=f"{head} — eigenvalues reported by the monitor")
        plotting.save_figure(fig, out / f"{prefix}eigenvalues.png")
        files[prefix + "eigenvalues"] = str(out / f"{prefix}eigenvalues.png")
    return files

