"""The plant node's parameter table (``maglev_plant``): the one place of its parameters'
defaults, ranges, units and descriptions (maglev_interfaces.parameters). The plant owns the
loop's run-wide facts (``owner``): the control rate, the computation delay, the vehicle file
and the model, which it declares on ``/maglev/loop`` for every other node."""
from maglev_interfaces import contract
from maglev_interfaces.parameters import Param, ParameterTable, run_id_param

#: the control (and plant step) rates a run, a scenario and the maglev CLI accept (Hz): below
#: 1 Hz nothing about a maglev loop is meaningful, above 20 kHz the sampled loop is the
#: continuous one to within the search's tolerance (maglev critical without --control-rate)
CONTROL_RATE_RANGE_HZ = (1.0, 20000.0)
#: the computation delays accepted (control periods): the sampled loop carries 8 states per
#: sample of delay, so 100 samples is an 828-state eigenproblem per evaluation

PLANT = ParameterTable("maglev_plant", [
    Param("vehicle_file", "string", "", "vehicle parameter file (\"\" = the installed TR08 file)",
          owner=True),
    Param("model", "string", "nonlinear", "plant model: the nonlinear magnets or the linearised "
          "Eq. 15", choices=("nonlinear", "linear"), owner=True),
    Param("mode", "string", "lockstep", "lock-step with the controllers, or free-running on a "
          "wall timer", choices=("lockstep", "freerun")),
    Param("control_rate_hz", "double", 1000.0, "control (and plant step) rate", unit="Hz",
          range=CONTROL_RATE_RANGE_HZ, owner=True),
    Param("delay_samples", "integer", 0, "computation delay d: the answer to step k is applied "
          "from step k + d", unit="samples", range=(0, 100), owner=True),
    Param("duration_s", "double", 0.0, "sim time to run; 0 = until stopped", unit="s",
          range=(0.0, 1e9)),
    Param("substeps", "integer", 1, "integration substeps per control step", range=(1, 1000)),
    Param("n_cars", "integer", 1, "cars of the train (1: the lone car, the one-car topics; N > 1: "
          "each car's topics under /maglev/car{i}/, the couplers of the vehicle file's train "
          "section; nonlinear model, lock-step, flat guideway)", range=(1, contract.MAX_CARS),
          owner=True),
    Param("disturbance_car", "integer", 1, "car i of the initial disturbance (a train)",
          range=(1, contract.MAX_CARS)),
    Param("disturbance_frame", "integer", 1, "frame j of the initial heave disturbance",
          range=(1, contract.N_FRAMES)),
    Param("disturbance_dz_m", "double", 1.0e-4, "initial heave disturbance of that frame (the "
          "paper's z_b1 = 0.1 mm); smaller than the 10 mm gap", unit="m", range=(-0.009, 0.009),
          exclusive_low=True, exclusive_high=True),
    Param("voltage_timeout_s", "double", 2.0, "wall-clock wait for a step's voltages", unit="s",
          range=(1e-3, 1e6), read_only=False),
    Param("startup_timeout_s", "double", 60.0, "wall-clock wait for the participants at start-up",
          unit="s", range=(1e-3, 1e6)),
    Param("stop_on_lock_s", "double", 0.5, "stop this long after a magnet locks; < 0: never",
          unit="s", range=(-1e9, 1e9)),
    Param("history_file", "string", "", "the .npz history written at exit (\"\" = none; streamed "
          "to history_file.part as the run goes)"),
    Param("history_max_bytes", "integer", 0, "rotate the history into a new segment "
          "(history_file's NAME_i.npz) once a segment holds this much (0: one file)", unit="B",
          range=(0, 2**62)),
    Param("history_max_duration_s", "double", 0.0, "rotate the history once a segment spans this "
          "much sim time (0: one file)", unit="s", range=(0.0, 1e9)),
    Param("diagnostics_period_s", "double", 1.0, "period of /diagnostics", unit="s (wall)",
          range=(1e-3, 1e6), read_only=False),
    Param("real_time_factor", "double", 1.0, "pace to this real-time factor; 0 = as fast as "
          "possible", range=(0.0, 1e6), read_only=False),
    Param("stall_republish_s", "double", 0.05, "say a step's gaps again after this wall time",
          unit="s", range=(1e-4, 10.0), read_only=False),
    Param("ack_from", "string_array", [], "names of the acknowledging participants (a recorder, "
          "the monitor) the loop waits for and starts with"),
    Param("ack_window_steps", "integer", contract.ACK_WINDOW_STEPS, "step k waits for "
          "acknowledgement of t_(k - window)", unit="steps", range=(1, contract.QOS_DEPTH - 2)),
    Param("guideway_json", "string", "", "the scenario's guideway irregularity (JSON of "
          "maglev_core.ride.guideway.parse_spec, docs/guideway.md); \"\" = a flat guideway"),
    Param("guideway_max_speed_mps", "double", 200.0, "fastest speed of the run: how much "
          "guideway to tabulate", unit="m/s", range=(0.0, 1e4)),
    Param("guideway_duration_s", "double", 60.0, "length of the run: how much guideway to "
          "tabulate", unit="s", range=(0.0, 1e9)),
    Param("publish_car_body", "bool", False, "publish /maglev/car_body every step (always with a "
          "guideway)"),
    Param("aero_events", "bool", False, "add the aero node's event increments (/maglev/aero_event, "
          "each car's) to the load: every step also waits for them (a scenario with aero.events)"),
    Param("faults_json", "string", "", "the run's faults, applied at their sim times (a JSON list of "
          "{t_s, type, target, ...}: magnet_out, sensor_bias, sensor_stuck, sensor_noise, sensor_dropout, "
          "controller_silent; maglev_core.faults, docs/faults.md); \"\" = none; the lone car's nonlinear "
          "plant in lock-step"),
    run_id_param(plant=True),
], summary="integrates the 36-state vehicle and serves the lock-step loop")
