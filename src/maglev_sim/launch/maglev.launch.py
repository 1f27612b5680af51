"""Bring up the maglev system with ``ros2 launch maglev_sim maglev.launch.py``.

Arguments:
  params_file             plant and aero parameters (default: share/maglev_sim/config/maglev_params.yaml)
  controller_params_file  controller gains (default: share/maglev_sim/config/controller_pd.yaml)
  controller              pd | pid | none (none: bring your own controller nodes)
  namespace               ROS namespace for the whole system ("" = /maglev/...)
  use_sim_time            nodes other than the plant follow /clock (default true)

The same nodes with the same parameters are what ``maglev run`` starts.
"""
import os

from ament_index_python.packages import get_package_share_directory
from launch import LaunchDescription
from launch.actions import DeclareLaunchArgument, OpaqueFunction
from launch.substitutions import LaunchConfiguration
from launch_ros.actions import Node


def _nodes(context):
    ns = LaunchConfiguration("namespace").perform(context)
    params = LaunchConfiguration("params_file").perform(context)
    ctl_params = LaunchConfiguration("controller_params_file").perform(context)
    controller = LaunchConfiguration("controller").perform(context)
    if controller not in ("pd", "pid", "none"):
        raise RuntimeError(f"controller:={controller!r}: expected pd, pid or none")
    sim_time = LaunchConfiguration("use_sim_time").perform(context).lower() in ("1", "true", "yes")
    nodes = [
        Node(package="maglev_sim", executable="plant", name="maglev_plant", namespace=ns,
             parameters=[params], output="screen"),
        Node(package="maglev_sim", executable="aero", name="maglev_aero", namespace=ns,
             parameters=[params], output="screen"),
    ]
    if controller != "none":
        for j in range(1, 5):
            nodes.append(Node(package="maglev_controller", executable=controller,
                              name=f"maglev_{controller}_frame{j}", namespace=ns,
                              parameters=[ctl_params, {"frame": j, "use_sim_time": sim_time}],
                              output="screen"))
    return nodes


def generate_launch_description():
    share = get_package_share_directory("maglev_sim")
    return LaunchDescription([
        DeclareLaunchArgument("params_file",
                              default_value=os.path.join(share, "config", "maglev_params.yaml")),
        DeclareLaunchArgument("controller_params_file",
                              default_value=os.path.join(share, "config", "controller_pd.yaml")),
        DeclareLaunchArgument("controller", default_value="pd", description="pd | pid | none"),
        DeclareLaunchArgument("namespace", default_value=""),
        DeclareLaunchArgument("use_sim_time", default_value="true"),
        OpaqueFunction(function=_nodes),
    ])
