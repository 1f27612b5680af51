"""The frame controllers' parameter tables (``maglev_{law}_frame{j}``, and the composed
process's ``maglev_controllers``). The gains' defaults are Table 1's first set. The loop's
control rate, delay and vehicle file are not here: the controllers learn them from the plant's
``/maglev/loop`` declaration."""
from maglev_controller.laws import LAWS as _LAW_CLASSES
from maglev_interfaces import contract
from maglev_interfaces.parameters import Param, ParameterTable, run_id_param

#: the laws a frame node can run: those of maglev_controller.laws (adding a law there is all)
LAWS = tuple(_LAW_CLASSES)
#: the gains accepted at start-up and at run time (V/m, V s/m, V/(m s)): a negative gain makes
#: a loop that locks a magnet at rest, and any gain beyond 1e7 saturates every coil
GAIN_RANGE = (0.0, 1.0e7)

CONTROLLER = ParameterTable("maglev_{law}_frame{j}", [
    Param("frame", "integer", 1, "maglev frame j this node controls (1 = front)",
          range=(1, contract.N_FRAMES)),
    Param("car", "integer", 0, "car i of a train this node's frame belongs to (its topics under "
          "/maglev/car{i}/); 0 = the lone car (the one-car topics)", range=(0, contract.MAX_CARS)),
    Param("n_cars", "integer", 1, "cars of the train (with car > 0): the feedforward holds the car "
          "at the train's equilibrium, every car's load and the couplers; must be the plant's",
          range=(1, contract.MAX_CARS)),
    Param("kp", "double", 1800.0, "proportional gain", unit="V/m", range=GAIN_RANGE, read_only=False),
    Param("kd", "double", 200.0, "derivative gain", unit="V s/m", range=GAIN_RANGE, read_only=False),
    Param("ki", "double", 50.0, "integral gain (pid only)", unit="V/(m s)", range=GAIN_RANGE,
          read_only=False),
    Param("known_events", "bool", False, "feed forward the known unsteady events too (their increments "
          "on /maglev/aero_known, docs/events.md); the lone car only"),
    Param("faults_json", "string", "", "the run's faults (the plant's faults_json): from the step stamped "
          "at a reported magnet_out, the feedforward shares that frame's load between its remaining "
          "magnets (docs/faults.md); \"\" = none"),
    Param("autostart", "bool", True, "configure and activate at start-up (false: the node waits "
          "unconfigured for `ros2 lifecycle set NODE configure`, then `activate`; it answers only "
          "while ACTIVE)"),
    Param("active_from_s", "double", 0.0, "answer the gaps stamped from this sim time on (a handover: "
          "the outgoing controller's active_until_s; docs/interfaces.md)", unit="s (sim)",
          range=(0.0, 1e9), read_only=False),
    Param("active_until_s", "double", 0.0, "answer the gaps stamped before this sim time only "
          "(0: no end); a time the frame has passed is refused", unit="s (sim)", range=(0.0, 1e9),
          read_only=False),
    run_id_param(),
], summary="computes one frame's four coil voltages from its gaps (PD or PID, Eq. 11); a managed "
   "(lifecycle) node that answers only while ACTIVE and within its declared window")

def table_for(law: str) -> ParameterTable:
    """The parameters of a frame node running ``law``: the frame and the gains the law has."""
    gains = _LAW_CLASSES[law].gain_names
    return CONTROLLER.without(*[g for g in ("kp", "kd", "ki") if g not in gains])


#: the parameters of a PD node: no integral gain
PD = table_for("pd")

COMPOSED = ParameterTable("maglev_controllers", [
    Param("law", "string", "pd", "control law of the four frame nodes", choices=LAWS),
    Param("n_cars", "integer", 1, "cars of the train: 1 hosts maglev_{law}_frame1..4 (the lone "
          "car), N > 1 the 4 N nodes maglev_{law}_car{i}_frame{j}", range=(1, contract.MAX_CARS)),
    Param("frames", "integer_array", [1, 2, 3, 4], "the frames hosted (of every car); the others are "
          "left to controllers of your own"),
], summary="hosts the four frame nodes maglev_{law}_frame1..4 (of a train, every car's) in one process")


def frame_node_name(law: str, frame: int, car: int = 0) -> str:
    """The name of a frame controller node: ``maglev_{law}_frame{j}``, of car i of a train
    ``maglev_{law}_car{i}_frame{j}``."""
    return f"maglev_{law}_frame{frame}" if not car else f"maglev_{law}_car{car}_frame{frame}"
