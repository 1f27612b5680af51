"""Issue 12, item 4: a map and a robust study on a real Dask cluster equal the serial ones
(and issue 25, part 3: an outcome map).

The cluster is real: `dask scheduler` and `dask worker --nworkers 2` run as separate
processes on 127.0.0.1 (random free ports, no dashboards), found through a scheduler
file; the test waits on the protocol (Client(scheduler_file=...) and
client.wait_for_workers), never on sleeps, and stops the processes it started.
"""
import os
import shutil
import signal
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

distributed = pytest.importorskip("distributed")

from maglev_core import load_vehicle_params  # noqa: E402
from maglev_core.study.engine import DaskEngine, SerialEngine, make_engine  # noqa: E402
from maglev_core.study.maps import MapSpec, compute_map  # noqa: E402
from maglev_core.study.robust import robust_study  # noqa: E402
from maglev_core.study.uncertainty import uncertainty_from_dict  # noqa: E402


def _dask_cli():
    exe = Path(sys.executable).with_name("dask")
    return str(exe) if exe.exists() else shutil.which("dask")


@pytest.fixture(scope="module")
def cluster(tmp_path_factory):
    dask = _dask_cli()
    assert dask, "the dask command (dask[distributed]) is not installed"
    d = tmp_path_factory.mktemp("dask")
    sfile = d / "scheduler.json"
    env = dict(os.environ, OMP_NUM_THREADS="1", OPENBLAS_NUM_THREADS="1", MKL_NUM_THREADS="1",
               DASK_DISTRIBUTED__WORKER__DAEMON="False")
    env.pop("DASK_SCHEDULER_ADDRESS", None)
    logs = [open(d / "scheduler.log", "w"), open(d / "worker.log", "w")]
    procs = [subprocess.Popen([dask, "scheduler", "--host", "127.0.0.1", "--port", "0",
                               "--no-dashboard", "--scheduler-file", str(sfile)],
                              env=env, cwd=d, stdout=logs[0], stderr=subprocess.STDOUT,
                              start_new_session=True)]
    try:
        procs.append(subprocess.Popen([dask, "worker", "--nworkers", "2", "--nthreads", "1",
                                       "--host", "127.0.0.1", "--no-dashboard",
                                       "--scheduler-file", str(sfile)],
                                      env=env, cwd=d, stdout=logs[1], stderr=subprocess.STDOUT,
                                      start_new_session=True))
        # Client(scheduler_file=...) waits for the file and the connection itself
        client = distributed.Client(scheduler_file=str(sfile), timeout=120)
        client.wait_for_workers(2, timeout=120)
        address = client.scheduler.address
        client.close()
        yield address
    finally:
        for p in reversed(procs):
            if p.poll() is None:
                os.killpg(p.pid, signal.SIGTERM)
        for p in reversed(procs):
            try:
                p.wait(timeout=30)
            except subprocess.TimeoutExpired:
                os.killpg(p.pid, signal.SIGKILL)
                p.wait()
        for f in logs:
            f.close()


def test_map_on_dask_equals_serial(cluster):
    """A 1 kHz (kp, kd) map for C_L 0.6 computed on the cluster equals the serial one,
    element for element (same chunking: results are bitwise the same)."""
    params = load_vehicle_params()
    spec = MapSpec((("kp", tuple(np.linspace(1200, 2000, 6))), ("kd", (150.0, 200.0, 250.0))),
                   (("cl", 0.6), ("control_rate", 1000.0)))
    serial = compute_map(params, spec, engine=SerialEngine(), chunk_size=5)
    with DaskEngine(cluster) as eng:
        assert eng.workers == 2
        dask_map = compute_map(params, spec, engine=eng, chunk_size=5)
    assert dask_map.info["engine"].startswith("dask at ")
    np.testing.assert_array_equal(dask_map.critical_speed_kmh, serial.critical_speed_kmh)
    np.testing.assert_array_equal(dask_map.mode_code, serial.mode_code)
    np.testing.assert_array_equal(dask_map.frequency_hz, serial.frequency_hz)


def test_outcome_map_on_dask_equals_serial(cluster):
    """An outcome map (issue 25, part 3: the nonlinear loop's outcome over kp and speed, two
    heaves) on the cluster equals the serial one with the same chunking, bit for bit."""
    from maglev_core.study.outcome_map import OutcomeMapSpec, compute_outcome_map
    params = load_vehicle_params()
    spec = OutcomeMapSpec((("kp", (1600.0, 1800.0)), ("speed_kmh", (400.0, 560.0))), (0.1, 3.0),
                          (("kd", 200.0), ("cl", 0.6)), 1000.0, 0, 4.0)
    serial = compute_outcome_map(params, spec, engine=SerialEngine(), chunk_size=3, progress=False)
    with DaskEngine(cluster) as eng:
        on_dask = compute_outcome_map(params, spec, engine=eng, chunk_size=3, progress=False)
    assert on_dask.info["engine"].startswith("dask at ") and on_dask.info["chunks"] == 3
    for k, v in serial.arrays.items():
        np.testing.assert_array_equal(on_dask.arrays[k], v, err_msg=k)
    assert sum(serial.counts().values()) == 8


def test_robust_on_dask_equals_serial_and_env_address(cluster, monkeypatch):
    """DASK_SCHEDULER_ADDRESS selects the cluster; the same seed gives the same numbers."""
    params = load_vehicle_params()
    spec = uncertainty_from_dict({"nominal": {"cl": 0.6}, "operating_speed_kmh": 500, "parameters": {
        "car_body_mass": {"distribution": "normal", "std": "5%"},
        "cl": {"distribution": "uniform", "bounds": [0.5, 0.7]}}}, params)
    serial = robust_study(params, spec, 30, seed=11, engine=SerialEngine(), chunk_size=8,
                          sobol_base=8, local=False)
    monkeypatch.setenv("DASK_SCHEDULER_ADDRESS", cluster)
    with make_engine() as eng:
        assert isinstance(eng, DaskEngine)
        on_dask = robust_study(params, spec, 30, seed=11, engine=eng, chunk_size=8,
                               sobol_base=8, local=False)
    np.testing.assert_array_equal(on_dask.critical_speed_kmh, serial.critical_speed_kmh)
    assert on_dask.sobol["ST"] == serial.sobol["ST"]


def test_unreachable_scheduler_is_a_clear_error():
    with pytest.raises(OSError, match="cannot reach the Dask scheduler at tcp://127.0.0.1:9"):
        DaskEngine("tcp://127.0.0.1:9", timeout=2)
