"""The aero node's parameter table (``maglev_aero``): the speed profile, the coefficients and
the publishing of the stamped load (maglev_interfaces.parameters)."""
from maglev_interfaces import contract
from maglev_interfaces.parameters import Param, ParameterTable, run_id_param

AERO = ParameterTable("maglev_aero", [
    Param("profile", "string", "constant", "speed profile", choices=("constant", "ramp", "table")),
    Param("kmh", "double", 0.0, "constant speed", unit="km/h", range=(0.0, 1e5)),
    Param("from_kmh", "double", 0.0, "ramp start speed", unit="km/h", range=(0.0, 1e5)),
    Param("to_kmh", "double", 0.0, "ramp end speed", unit="km/h", range=(0.0, 1e5)),
    Param("rate_kmh_per_s", "double", 1.0, "ramp rate", unit="km/h per s of sim time",
          range=(0.0, 1e6), exclusive_low=True),
    Param("start_s", "double", 0.0, "sim time the ramp starts", unit="s", range=(0.0, 1e9)),
    Param("table_t_s", "double_array", [0.0, 1.0], "table: sim times, increasing", unit="s"),
    Param("table_kmh", "double_array", [0.0, 0.0], "table: speeds at table_t_s", unit="km/h"),
    Param("cl", "double", 0.0, "lift coefficient C_L (up +)", range=(-100.0, 100.0)),
    Param("cth", "double", 0.0, "pitching-moment coefficient C_theta", range=(-100.0, 100.0)),
    Param("cars_cl", "double_array", [], "a train: each car's C_L, car 1 first (one load per car on "
          "/maglev/car{i}/aero); empty = the lone car of cl and cth"),
    Param("cars_cth", "double_array", [], "a train: each car's C_theta (as many as cars_cl)"),
    Param("events_json", "string", "", "unsteady aerodynamic events (a JSON list of {preset, t0, car} "
          "or {shape, dcl, dcth, tau, t0, car}, docs/events.md): their load increments go out on "
          "/maglev/aero_event with each sample; \"\" = none"),
    Param("publish_rate_hz", "double", 100.0, "samples per second of sim time", unit="Hz",
          range=(0.0, 1e5), exclusive_low=True),
    Param("lead_periods", "integer", contract.AERO_LEAD_PERIODS, "samples published ahead of "
          "the latest /clock", range=(1, 100000)),
    Param("batch_period_s", "double", 0.005, "nap after reading /clock (at most a quarter of the "
          "lead at the measured rate)", unit="s (wall)", range=(0.0, 1.0)),
    run_id_param(),
], summary="publishes the speed, the steady aerodynamic load (Eq. 4) and the events' increments, "
   "stamped ahead of /clock")
