"""Controllers for the maglev simulation (ROS 2 nodes and control laws)."""
