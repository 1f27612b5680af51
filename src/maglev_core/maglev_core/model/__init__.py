"""The vehicle model: parameters (the vehicle file), gains, the aerodynamic load and its
equilibrium, the linearised state space, and the nonlinear and linear plants.

Rooms: :mod:`.params` (VehicleParams, the vehicle file, the vehicle's dimensions),
:mod:`.gains` (Eq. 11), :mod:`.equilibrium` (Eqs. 4, 6, 12-14), :mod:`.statespace`
(Eqs. 2, 3, 7, 10, 11, 15-17 and the reduced loop), :mod:`.plant` (time steppers).
The names below are the model's public face, so ``from maglev_core import model;
model.equilibrium(...)`` reads as the paper does; new code may import from the rooms.
"""
from maglev_core.model.params import (DOF_NAMES, N_DOF, N_MAGNETS, N_STATES, STATE_NAMES,
                                      ParameterError, VehicleParams, load_vehicle_params,
                                      params_from_dict)
from maglev_core.model.gains import Gains, LoopGains, gains_to_dict, loop_gains, simplify_gains
from maglev_core.model.equilibrium import (KMH, AeroLoad, Equilibrium, aero_load, dynamic_pressure,
                                           equilibrium, equilibrium_at_pressure, equilibrium_forces,
                                           equilibrium_forces_at_pressure, linearisation_constants,
                                           magnet_load_slope, magnet_lock_pressure,
                                           moment_distribution, speed_from_dynamic_pressure)
from maglev_core.model.statespace import (ReducedLoop, StateSpace, gap_output_matrix,
                                          reduced_closed_loop, reduced_feedback, reduced_open_loop,
                                          state_space, structural_eigenvalues, structure)

__all__ = [
    "DOF_NAMES", "N_DOF", "N_MAGNETS", "N_STATES", "STATE_NAMES", "ParameterError",
    "VehicleParams", "load_vehicle_params", "params_from_dict",
    "Gains", "LoopGains", "gains_to_dict", "loop_gains", "simplify_gains",
    "KMH", "AeroLoad", "Equilibrium", "aero_load", "dynamic_pressure", "equilibrium",
    "equilibrium_at_pressure", "equilibrium_forces", "equilibrium_forces_at_pressure",
    "linearisation_constants", "magnet_load_slope", "magnet_lock_pressure", "moment_distribution",
    "speed_from_dynamic_pressure",
    "ReducedLoop", "StateSpace", "gap_output_matrix", "reduced_closed_loop", "reduced_feedback",
    "reduced_open_loop", "state_space", "structural_eigenvalues", "structure",
]
