# A passing train's pressure pulse at 400 km/h (issue: unsteady aerodynamic events): the
# steady lift C_L = 0.6 sets the equilibrium and the controllers' feedforward; the pulse
# (preset passing_train: a 0.1 s one-minus-cosine of dC_L 0.2, dC_theta 0.3, docs/events.md)
# arrives at t = 0.5 s and the loop must reject it. The aero node samples the load at the
# control rate, so the plant holds each sample one period, as the core's nonlinear event
# response does: `maglev event --speed 400 --cl 0.6 --event passing_train:0.5
# --control-rate 1000 --plant nonlinear` predicts the smallest gap this run records.
name: passing_train_400
duration_s: 3.0
control_rate_hz: 1000
plant: {model: nonlinear, mode: lockstep}
speed: {profile: constant, kmh: 400.0}
aero:
  cl: 0.6
  cth: 0.0
  publish_rate_hz: 1000
  events: [{preset: passing_train, t0: 0.5}]
controller: {type: pd, kp: 1800.0, kd: 200.0}
disturbance: {frame: 1, dz_m: 0.0}
record: true
