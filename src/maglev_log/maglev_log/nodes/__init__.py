"""The log's ROS nodes, beside its format: the recorder (every contract topic to a rosbag2-style
MCAP bag, losslessly) and the replay (a log back on its topics). The only rclpy code of
maglev_log; the format, the reader and the analysis (the package's other modules) import no
ROS. Executables: ``ros2 run maglev_log recorder|replay`` (also installed as
``maglev_monitor recorder|replay``, their names before the log and its nodes were put together).
"""
