"""One BLAS thread in the nodes and the study workers (maglev_core.blas).

OpenBLAS's idle threads spin: in the stability monitor they took 70 % of its CPU (a whole
core of this 2-core machine) for 28-state eigenvalue problems, which slowed the loop beside
it. ``one_blas_thread`` must bring every loaded BLAS to one thread, also one loaded after
the call (scipy.linalg on first use), through the variables it sets.
"""
import os
import subprocess
import sys

import pytest

threadpoolctl = pytest.importorskip("threadpoolctl")

SCRIPT = r"""
import os, sys
for v in ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS"):
    os.environ.pop(v, None)
import numpy as np                       # numpy's BLAS loads now
from maglev_core.blas import one_blas_thread
from threadpoolctl import threadpool_info
before = [i["num_threads"] for i in threadpool_info() if i["user_api"] == "blas"]
one_blas_thread(environ=True)
import scipy.linalg                      # scipy's BLAS loads after the call
scipy.linalg.expm(np.eye(3))
after = [(i["prefix"], i["num_threads"]) for i in threadpool_info() if i["user_api"] == "blas"]
print(max(before), after)
"""


def test_one_blas_thread_covers_a_blas_loaded_later():
    env = {k: v for k, v in os.environ.items() if not k.endswith("_NUM_THREADS")}
    out = subprocess.run([sys.executable, "-c", SCRIPT], capture_output=True, text=True, env=env,
                         check=True).stdout.split(" ", 1)
    before, after = int(out[0]), eval(out[1])  # noqa: S307 - our own repr
    assert len(after) >= 2, after            # numpy's and scipy's
    assert all(n == 1 for _, n in after), after
    if (os.cpu_count() or 1) > 1:
        assert before > 1                    # the test means something: BLAS had threads


def test_every_node_main_limits_blas():
    """Every node executable starts with ros_node.prepare_process (run_node calls it first),
    which sets the limit."""
    import ast
    from pathlib import Path
    src = Path(__file__).resolve().parent.parent / "src"
    tree = ast.parse((src / "maglev_interfaces/maglev_interfaces/ros_node.py").read_text())
    funcs = {n.name: n for n in ast.walk(tree) if isinstance(n, ast.FunctionDef)}

    def calls(fn):
        return [n.func.id for n in ast.walk(fn) if isinstance(n, ast.Call) and isinstance(n.func, ast.Name)]
    assert "one_blas_thread" in calls(funcs["prepare_process"])
    c = calls(funcs["run_node"])
    assert "prepare_process" in c and c.index("prepare_process") < c.index("make_node")
    nodes = [f for f in src.glob("maglev_*/maglev_*/**/*_node.py") if f.name != "ros_node.py"]
    assert len(nodes) >= 6
    for f in nodes:
        main = next(n for n in ast.walk(ast.parse(f.read_text()))
                    if isinstance(n, ast.FunctionDef) and n.name in ("main", "_main"))
        body = [b for b in main.body if not (isinstance(b, ast.Expr) and isinstance(b.value, ast.Constant))]
        first = ast.unparse(body[0])         # the first statement after the docstring
        assert (first.startswith("return run_node(") or first == "prepare_process()"
                or "plant_node.main(" in first), \
            f"{f.name}: {main.name}() starts with {first!r}, not run_node / prepare_process"
