"""``loop``: the plant and the four frame controllers in one process (ROS 2 composition).

``ros2 run maglev_bringup loop --ros-args --params-file F`` hosts the nodes ``maglev_plant``
and ``maglev_{law}_frame1..4`` (``law`` from the section ``maglev_controllers``, pd or pid),
each with its own section of F, its own parameters and parameter services, and the same
topics as when they run in processes of their own (``maglev_sim plant`` and
``maglev_controller controllers``). What changes is the thread the step takes: the plant
publishes the gaps of step k, the controllers of the same process answer them in the same
thread (DDS hands a message to a subscriber of the same process while the publisher
publishes), and the plant takes the four voltages without waiting for another process to
be woken. On a 2-core machine that is most of a step's cost (``maglev run`` uses this
unless the scenario says ``controller: {process: own}``).

A controller of your own still goes in a process of its own: ``controller: {type:
external}`` runs the plant alone.
"""
from __future__ import annotations

import sys

from maglev_controller.controller_node import composed
from maglev_core.errors import MaglevError
from maglev_sim import plant_node


def make_loop():
    """The plant node with the four controller nodes co-hosted (their parameter services are
    served beside the plant's; they are destroyed with it)."""
    plant = plant_node.PlantNode()
    try:
        ctl = composed()
    except MaglevError as exc:         # a controller parameter (law, frame, gains)
        plant.destroy_node()
        raise plant_node.PlantError(f"controllers: {exc}") from None
    plant.cohost(ctl)
    return plant


def main(args=None):
    return plant_node.main(args, make=make_loop)


if __name__ == "__main__":
    sys.exit(main())
