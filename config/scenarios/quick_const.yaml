# Short constant-speed run below the 1 kHz critical speed (smoke test).
duration_s: 2.0
control_rate_hz: 1000
plant: {model: nonlinear}
speed: {profile: constant, kmh: 400}
aero: {cl: 0.6, cth: 0.0}
controller: {type: pd, kp: 1800, kd: 200}
disturbance: {frame: 1, dz_m: 1.0e-4}
