"""The stability monitor's parameter table (``maglev_monitor``). The loop's control rate,
delay and vehicle file come from the plant's ``/maglev/loop`` declaration, not from here."""
from maglev_interfaces import contract
from maglev_interfaces.parameters import Param, ParameterTable, run_id_param

MONITOR = ParameterTable("maglev_monitor", [
    Param("update_rate_hz", "double", 50.0, "eigen updates per second of sim time, at most",
          unit="Hz", range=(0.0, 1e6), exclusive_low=True),
    Param("warn_margin_kmh", "double", 20.0, "WARN below this margin to the predicted critical "
          "speed", unit="km/h", range=(0.0, 1e5)),
    Param("window_s", "double", 4.0, "sliding window of the measured verdict", unit="s (sim)",
          range=(1e-3, 1e6)),
    Param("stale_after_s", "double", 1.0, "inputs stale after this wall time", unit="s (wall)",
          range=(1e-3, 1e6), read_only=False),
    Param("diagnostics_period_s", "double", 0.2, "period of /diagnostics", unit="s (wall)",
          range=(1e-3, 1e6), read_only=False),
    Param("result_file", "string", "", "JSON written at exit (\"\" = none)"),
    Param("faults_json", "string", "", "the run's faults (the plant's faults_json): from the sim time of a "
          "reported magnet_out the predictions are the degraded vehicle's (docs/faults.md); \"\" = none"),
    Param("fault_detection", "bool", True, "fault detection and isolation: read the currents and every "
          "frame's voltages beside the gaps and name a faulty sensor, coil or controller (docs/faults.md; "
          "the lone car's nonlinear plant)"),
    Param("ack_period_steps", "integer", 10, "acknowledge on /maglev/progress every this many gaps",
          range=(1, contract.ACK_WINDOW_STEPS)),
    Param("batch_period_s", "double", 0.005, "nap after taking gaps, to take them in batches "
          "(never more than a quarter of the acknowledgement window at the measured rate)",
          unit="s (wall)", range=(0.0, 1.0)),
    Param("n_cars", "integer", 1, "cars of the train watched (every car's gaps, load and gains under "
          "/maglev/car{i}/); must be the plant's", range=(1, contract.MAX_CARS)),
    Param("past_boundary", "bool", True, "compute what lies past the predicted critical speed for the "
          "loop that runs (the nonlinear outcome at 1.05, 1.1 and 1.2 of it, and the kind of bifurcation), "
          "once per loop, in a worker process"),
    run_id_param(),
], summary="computes the closed-loop eigenvalues online and flags the failure modes")
