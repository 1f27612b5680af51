# The paper's three-car train (Sec. 6: C_L 0.6/0.1/0.35, C_theta 1.0/0.035/0.78 for the front,
# middle and rear car) ramped through the critical speed of its 1 kHz sampled loop (maglev
# critical --cars config/train_tr08_3car.yaml --control-rate 1000: 565.4 km/h, dynamic, the rear
# car's frame 4; the continuous loop: 617.2 km/h). kp 1800, kd 200 on all 12 frames; couplers of
# the vehicle file's train section. Nonlinear plant, lock-step over ROS 2, the online monitor of
# the train (it flags the failure with its car), recorded (docs/train.md).
name: train3_ramp
duration_s: 14.0
control_rate_hz: 1000
plant: {model: nonlinear, mode: lockstep}
speed: {profile: ramp, from_kmh: 530.0, to_kmh: 600.0, rate_kmh_per_s: 5.0}
train: {file: train_tr08_3car.yaml, disturbance_car: 1}
controller: {type: pd, kp: 1800.0, kd: 200.0}
disturbance: {frame: 1, dz_m: 1.0e-4}
record: true
# the train's model update (its 108-state sampled loop decomposed, and its continuous margin)
# costs ~6 ms against 0.5 ms of one car: 10 updates a second of sim time (the ramp moves 0.5 km/h
# between two, a tenth of the 1 % the failure speed is judged by) rather than the default 50
monitor: {update_rate_hz: 10.0}
