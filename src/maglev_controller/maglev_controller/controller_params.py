"""The frame controllers' parameter tables (``maglev_{law}_frame{j}``, and the composed
process's ``maglev_controllers``). The gains' defaults are Table 1's first set. The loop's
control rate, delay and vehicle file are not here: the controllers learn them from the plant's
``/maglev/loop`` declaration."""
from maglev_interfaces import contract
from maglev_interfaces.parameters import Param, ParameterTable

#: the laws a frame node can run (maglev_controller.laws)
LAWS = ("pd", "pid")
#: the gains accepted at start-up and at run time (V/m, V s/m, V/(m s)): a negative gain makes
#: a loop that locks a magnet at rest, and any gain beyond 1e7 saturates every coil
GAIN_RANGE = (0.0, 1.0e7)

CONTROLLER = ParameterTable("maglev_{law}_frame{j}", [
    Param("frame", "integer", 1, "maglev frame j this node controls (1 = front)",
          range=(1, contract.N_FRAMES)),
    Param("kp", "double", 1800.0, "proportional gain", unit="V/m", range=GAIN_RANGE, read_only=False),
    Param("kd", "double", 200.0, "derivative gain", unit="V s/m", range=GAIN_RANGE, read_only=False),
    Param("ki", "double", 50.0, "integral gain (pid only)", unit="V/(m s)", range=GAIN_RANGE,
          read_only=False),
], summary="computes one frame's four coil voltages from its gaps (PD or PID, Eq. 11)")

#: the parameters of a PD node: no integral gain
PD = CONTROLLER.without("ki")

COMPOSED = ParameterTable("maglev_controllers", [
    Param("law", "string", "pd", "control law of the four frame nodes", choices=LAWS),
], summary="hosts the four frame nodes maglev_{law}_frame1..4 in one process")
