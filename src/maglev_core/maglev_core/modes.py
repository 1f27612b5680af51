"""The names of the failure modes (paper Section 5): one place for the whole project.

``dynamic_instability``  a complex eigenvalue pair crosses (a growing oscillation);
``static_instability``   a real eigenvalue crosses zero (a growing drift);
``magnet_lock``          Eq. (14) fails: some equilibrium magnet force F_m0,jk <= 0;
``stable``               none of them.
"""
DYNAMIC = "dynamic_instability"
STATIC = "static_instability"
MAGNET_LOCK = "magnet_lock"
STABLE = "stable"
#: the three failure modes, in the paper's order
FAILURE_MODES = (DYNAMIC, STATIC, MAGNET_LOCK)
#: every value a mode field takes
MODES = (STABLE,) + FAILURE_MODES
#: integer codes of the modes (netCDF-friendly arrays of a map or a study): index into MODES
MODE_CODE = {m: i for i, m in enumerate(MODES)}
