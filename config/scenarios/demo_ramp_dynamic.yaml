# Default demo (make demo): a speed ramp with upward lift C_L = 0.6 through
# the dynamic critical speed of the 1 kHz sampled loop (468.3 km/h; the
# paper's continuous loop: 518.9 km/h). kp 1800, kd 200: Table 1's first
# gain set. Nonlinear plant, lock-step over ROS 2.
name: demo_ramp_dynamic
duration_s: 24.0
control_rate_hz: 1000
plant: {model: nonlinear, mode: lockstep}
speed: {profile: ramp, from_kmh: 380.0, to_kmh: 520.0, rate_kmh_per_s: 6.0}
aero: {cl: 0.6, cth: 0.0}
controller: {type: pd, kp: 1800.0, kd: 200.0}
disturbance: {frame: 1, dz_m: 1.0e-4}
record: true
