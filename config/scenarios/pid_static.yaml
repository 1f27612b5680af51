# Paper Fig. 10: PID (ki = 50) with downward lift; static instability near
# 757 km/h shows as a slow oscillating divergence.
name: pid_static
duration_s: 40.0
control_rate_hz: 1000
plant: {model: nonlinear}
speed: {profile: constant, kmh: 770.0}
aero: {cl: -0.6}
controller: {type: pid, kp: 1400.0, kd: 160.0, ki: 50.0}
