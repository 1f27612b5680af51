# GENERATED from the nodes' parameter tables by `python -m maglev_bringup.param_docs --write`:
# do not edit (change the table, e.g. src/maglev_sim/maglev_sim/plant_params.py).
# ROS 2 parameters for `ros2 launch maglev_bringup maglev.launch.py` without a scenario;
# node names are those the launch file gives. A scenario (`scenario:=FILE`) sets
# its own values through the same tables.
# The plant owns the loop's control rate, delay and vehicle file: the other nodes learn
# them from its /maglev/loop declaration and have no such parameters.
/**/maglev_plant:
  ros__parameters:
    vehicle_file: ""  # vehicle parameter file ("" = the installed TR08 file); text
    model: "nonlinear"  # plant model: the nonlinear magnets or the linearised Eq. 15; nonlinear | linear
    mode: "lockstep"  # lock-step with the controllers, or free-running on a wall timer; lockstep | freerun
    control_rate_hz: 1000.0  # control (and plant step) rate (Hz); [1.0, 20000]
    delay_samples: 0  # computation delay d: the answer to step k is applied from step k + d (samples); [0, 100]
    duration_s: 0.0  # sim time to run; 0 = until stopped (s); [0.0, 1000000000]
    substeps: 1  # integration substeps per control step; [1, 1000]
    n_cars: 1  # cars of the train (1: the lone car, the one-car topics; N > 1: each car's topics under /maglev/car{i}/, the couplers of the vehicle file's train section; nonlinear model, lock-step, flat guideway); [1, 8]
    disturbance_car: 1  # car i of the initial disturbance (a train); [1, 8]
    disturbance_frame: 1  # frame j of the initial heave disturbance; [1, 4]
    disturbance_dz_m: 0.0001  # initial heave disturbance of that frame (the paper's z_b1 = 0.1 mm); smaller than the 10 mm gap (m); (-0.009, 0.009)
    voltage_timeout_s: 2.0  # wall-clock wait for a step's voltages (s); [0.001, 1000000]
    startup_timeout_s: 60.0  # wall-clock wait for the participants at start-up (s); [0.001, 1000000]
    stop_on_lock_s: 0.5  # stop this long after a magnet locks; < 0: never (s); [-1000000000, 1000000000]
    history_file: ""  # the .npz history written at exit ("" = none; streamed to history_file.part as the run goes); text
    history_max_bytes: 0  # rotate the history into a new segment (history_file's NAME_i.npz) once a segment holds this much (0: one file) (B); [0, 4611686018427387904]
    history_max_duration_s: 0.0  # rotate the history once a segment spans this much sim time (0: one file) (s); [0.0, 1000000000]
    diagnostics_period_s: 1.0  # period of /diagnostics (s (wall)); [0.001, 1000000]
    real_time_factor: 1.0  # pace to this real-time factor; 0 = as fast as possible; [0.0, 1000000]
    stall_republish_s: 0.05  # say a step's gaps again after this wall time (s); [0.0001, 10.0]
    ack_window_steps: 80  # step k waits for acknowledgement of t_(k - window) (steps); [1, 98]
    guideway_json: ""  # the scenario's guideway irregularity (JSON of maglev_core.ride.guideway.parse_spec, docs/guideway.md); "" = a flat guideway; text
    guideway_max_speed_mps: 200.0  # fastest speed of the run: how much guideway to tabulate (m/s); [0.0, 10000]
    guideway_duration_s: 60.0  # length of the run: how much guideway to tabulate (s); [0.0, 1000000000]
    publish_car_body: false  # publish /maglev/car_body every step (always with a guideway); true | false
    aero_events: false  # add the aero node's event increments (/maglev/aero_event, each car's) to the load: every step also waits for them (a scenario with aero.events); true | false
    faults_json: ""  # the run's faults, applied at their sim times (a JSON list of {t_s, type, target, ...}: magnet_out, sensor_bias, sensor_stuck, sensor_noise, sensor_dropout, controller_silent; maglev_core.faults, docs/faults.md); "" = none; the lone car's nonlinear plant in lock-step; text
    run_id: ""  # this run's identity, carried by every message of the run (letters, digits, _ and -; "" = a fresh random one); text
/**/maglev_aero:
  ros__parameters:
    profile: "ramp"  # launch demo (default "constant"); speed profile; constant | ramp | table
    kmh: 0.0  # constant speed (km/h); [0.0, 100000]
    from_kmh: 380.0  # launch demo (default 0.0); ramp start speed (km/h); [0.0, 100000]
    to_kmh: 520.0  # launch demo (default 0.0); ramp end speed (km/h); [0.0, 100000]
    rate_kmh_per_s: 6.0  # launch demo (default 1.0); ramp rate (km/h per s of sim time); (0.0, 1000000]
    start_s: 0.0  # sim time the ramp starts (s); [0.0, 1000000000]
    table_t_s: [0.0, 1.0]  # table: sim times, increasing (s); list of numbers
    table_kmh: [0.0, 0.0]  # table: speeds at table_t_s (km/h); list of numbers
    cl: 0.6  # launch demo (default 0.0); lift coefficient C_L (up +); [-100.0, 100.0]
    cth: 0.0  # pitching-moment coefficient C_theta; [-100.0, 100.0]
    events_json: ""  # unsteady aerodynamic events (a JSON list of {preset, t0, car} or {shape, dcl, dcth, tau, t0, car}, docs/events.md): their load increments go out on /maglev/aero_event with each sample; "" = none; text
    publish_rate_hz: 100.0  # samples per second of sim time (Hz); (0.0, 100000]
    lead_periods: 5  # samples published ahead of the latest /clock; [1, 100000]
    batch_period_s: 0.005  # nap after reading /clock (at most a quarter of the lead at the measured rate) (s (wall)); [0.0, 1.0]
    run_id: ""  # the run to follow: messages of any other run are ignored and counted ("" = the run the plant declares on /maglev/loop, the latest); text
/**/maglev_monitor:
  ros__parameters:
    update_rate_hz: 50.0  # eigen updates per second of sim time, at most (Hz); (0.0, 1000000]
    warn_margin_kmh: 20.0  # WARN below this margin to the predicted critical speed (km/h); [0.0, 100000]
    window_s: 4.0  # sliding window of the measured verdict (s (sim)); [0.001, 1000000]
    stale_after_s: 1.0  # inputs stale after this wall time (s (wall)); [0.001, 1000000]
    diagnostics_period_s: 0.2  # period of /diagnostics (s (wall)); [0.001, 1000000]
    result_file: ""  # JSON written at exit ("" = none); text
    faults_json: ""  # the run's faults (the plant's faults_json): from the sim time of a reported magnet_out the predictions are the degraded vehicle's (docs/faults.md); "" = none; text
    fault_detection: true  # fault detection and isolation: read the currents and every frame's voltages beside the gaps and name a faulty sensor, coil or controller (docs/faults.md; the lone car's nonlinear plant); true | false
    ack_period_steps: 10  # acknowledge on /maglev/progress every this many gaps; [1, 80]
    batch_period_s: 0.005  # nap after taking gaps, to take them in batches (never more than a quarter of the acknowledgement window at the measured rate) (s (wall)); [0.0, 1.0]
    n_cars: 1  # cars of the train watched (every car's gaps, load and gains under /maglev/car{i}/); must be the plant's; [1, 8]
    past_boundary: true  # compute what lies past the predicted critical speed for the loop that runs (the nonlinear outcome at 1.05, 1.1 and 1.2 of it, and the kind of bifurcation), once per loop, in a worker process; true | false
    run_id: ""  # the run to follow: messages of any other run are ignored and counted ("" = the run the plant declares on /maglev/loop, the latest); text
