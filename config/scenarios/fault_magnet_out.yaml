# The degraded vehicle: f1m1's coil is open from the start (t_s = 0) and its supply reports it, so
# frame 1's controller shares the frame's load between its three remaining magnets
# (docs/faults.md). C_L = 0.6, PD 1800/200 at 1 kHz: the healthy vehicle's critical speed is
# 468.3 km/h, the degraded one's 634.1 km/h (`maglev critical --cl 0.6 --control-rate 1000
# --magnets-out f1m1`); the ramp from 560 km/h crosses it at about 12.4 s. At 2.0 s the gap
# sensor of f2m3 starts reading 0.5 mm long.
name: fault_magnet_out
duration_s: 24.0
control_rate_hz: 1000
plant: {model: nonlinear, mode: lockstep}
speed: {profile: ramp, from_kmh: 560.0, to_kmh: 700.0, rate_kmh_per_s: 6.0}
aero: {cl: 0.6, cth: 0.0}
controller: {type: pd, kp: 1800.0, kd: 200.0}
disturbance: {frame: 1, dz_m: 1.0e-4}
faults:
  - {t_s: 0.0, type: magnet_out, target: f1m1}
  - {t_s: 2.0, type: sensor_bias, target: f2m3, bias_m: 5.0e-4}
record: true
