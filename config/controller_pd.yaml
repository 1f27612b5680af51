# Gains for the per-frame controllers (Table 1's first set). The frame
# parameter is set per node by the launch file.
/**:
  ros__parameters:
    kp: 1800.0                # V/m
    kd: 200.0                 # V s/m
    ki: 50.0                  # V/(m s), pid only
    control_rate_hz: 1000.0
