"""The plant's free-running driver (``mode: freerun``): steps on a wall timer and holds the latest
good voltages of each frame, whatever their stamp; no window, no answers waited for.

For a controller on real hardware timing, or to watch a loop without lock-step; runs are then
not reproducible. The lock-step driver is the plant's own (:meth:`PlantNode._run_lockstep`).
"""
from __future__ import annotations

import time


def run_freerun(plant, steps) -> int:
    """Run ``plant`` (a :class:`maglev_sim.plant_node.PlantNode`) for ``steps`` steps (None: until
    stopped); returns the exit status."""
    server = plant.server
    k = 0
    next_t = time.monotonic()
    while (steps is None or k < steps) and not server.stop():
        t_ns = k * plant.T_ns
        plant.step = k
        server.drain_inputs()         # acknowledgements and the aero samples
        plant.apply_inputs(t_ns)      # the latest sample stamped <= t_k held so far
        plant.publish_step(t_ns, new_step=False)
        server.serve_cohosted(None)
        next_t += plant.T
        while True:
            remaining = next_t - time.monotonic()
            if remaining <= 0:
                break
            ready = server.loop.wait(remaining)
            if ready:
                server.serve_cohosted(None, ready)
            server.take_answers(None)
            server.drain_inputs()
        plant._coil_given(server.voltages, server.voltages)
        plant.plant.step(server.voltages, plant.T)
        k += 1
        plant.step = k
        if not plant.check_state():
            break
        plant._diagnostics()
    if server.stop():
        plant.status = "interrupted"
    elif plant.status == "running":
        plant.status = "finished"
    return 0
