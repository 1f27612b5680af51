# Downward lift C_L = -0.6, kp 1400, kd 160 (Table 1): static instability at
# 757.0 km/h, the same for continuous and 1 kHz control.
name: static_ramp
duration_s: 20.0
control_rate_hz: 1000
plant: {model: nonlinear}
speed: {profile: ramp, from_kmh: 700.0, to_kmh: 800.0, rate_kmh_per_s: 5.0}
aero: {cl: -0.6, cth: 0.0}
controller: {type: pd, kp: 1400.0, kd: 160.0}
