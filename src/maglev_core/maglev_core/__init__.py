"""Physics core of the maglev vertical-stability model (no ROS imports).

Parameters -> equilibrium -> state space -> eigen-analysis -> critical speed:

>>> from maglev_core import load_vehicle_params, Gains, critical_speed
>>> p = load_vehicle_params()
>>> round(critical_speed(p, 0.6, 0.0, Gains(1800, 200)).critical_speed_kmh, 1)
518.9
"""
from maglev_core.model.params import ParameterError, VehicleParams, load_vehicle_params, params_from_dict
from maglev_core.model import (AeroLoad, Equilibrium, Gains, StateSpace, aero_load, dynamic_pressure,
                    equilibrium, magnet_lock_pressure, state_space, KMH)
from maglev_core.modes import DYNAMIC, STATIC, MAGNET_LOCK, STABLE, FAILURE_MODES
from maglev_core.analysis.eigen import CriticalEigenvalue, EigenAnalysis, eigen_analysis, operating_point
from maglev_core.analysis.search import CriticalSpeed, CriticalSpeedSolver, critical_speed
from maglev_core.analysis.sweeps import (LocusResult, SweepResult, critical_speed_sweep, eigenvalue_locus,
                     paper_tables)
from maglev_core.analysis.response import TimeResponse, linear_response

__all__ = [
    "ParameterError", "VehicleParams", "load_vehicle_params", "params_from_dict",
    "AeroLoad", "Equilibrium", "Gains", "StateSpace", "aero_load", "dynamic_pressure",
    "equilibrium", "magnet_lock_pressure", "state_space", "KMH",
    "CriticalEigenvalue", "CriticalSpeed", "CriticalSpeedSolver", "EigenAnalysis",
    "DYNAMIC", "STATIC", "MAGNET_LOCK", "STABLE", "FAILURE_MODES",
    "critical_speed", "eigen_analysis", "operating_point",
    "LocusResult", "SweepResult", "critical_speed_sweep", "eigenvalue_locus", "paper_tables",
    "TimeResponse", "linear_response",
]
