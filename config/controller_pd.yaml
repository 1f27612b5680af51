# GENERATED from maglev_controller/controller_params.py by
# `python -m maglev_bringup.param_docs --write`: do not edit.
# Gains of the per-frame controllers; the launch file sets `frame` per node.
/**:
  ros__parameters:
    car: 0  # car i of a train this node's frame belongs to (its topics under /maglev/car{i}/); 0 = the lone car (the one-car topics); [0, 8]
    n_cars: 1  # cars of the train (with car > 0): the feedforward holds the car at the train's equilibrium, every car's load and the couplers; must be the plant's; [1, 8]
    kp: 1800.0  # proportional gain (V/m); [0.0, 10000000]
    kd: 200.0  # derivative gain (V s/m); [0.0, 10000000]
    ki: 50.0  # integral gain (pid only) (V/(m s)); [0.0, 10000000]
    known_events: false  # feed forward the known unsteady events too (their increments on /maglev/aero_known, docs/events.md); the lone car only; true | false
    faults_json: ""  # the run's faults (the plant's faults_json): from the step stamped at a reported magnet_out, the feedforward shares that frame's load between its remaining magnets (docs/faults.md); "" = none; text
    autostart: true  # configure and activate at start-up (false: the node waits unconfigured for `ros2 lifecycle set NODE configure`, then `activate`; it answers only while ACTIVE); true | false
    active_from_s: 0.0  # answer the gaps stamped from this sim time on (a handover: the outgoing controller's active_until_s; docs/interfaces.md) (s (sim)); [0.0, 1000000000]
    active_until_s: 0.0  # answer the gaps stamped before this sim time only (0: no end); a time the frame has passed is refused (s (sim)); [0.0, 1000000000]
    run_id: ""  # the run to follow: messages of any other run are ignored and counted ("" = the run the plant declares on /maglev/loop, the latest); text
