# Pitching moment C_theta = 1.2, kp 1800, kd 260 (paper Fig. 18): no
# dynamic instability; the rear magnet f4m4 loses its equilibrium force at
# 902.5 km/h (Eq. 14) and then pulls itself onto the rail.
name: magnet_lock_ramp
duration_s: 24.0
control_rate_hz: 1000
plant: {model: nonlinear, stop_on_lock_s: 0.5}
speed: {profile: ramp, from_kmh: 860.0, to_kmh: 960.0, rate_kmh_per_s: 5.0}
aero: {cl: 0.0, cth: 1.2}
controller: {type: pd, kp: 1800.0, kd: 260.0}
