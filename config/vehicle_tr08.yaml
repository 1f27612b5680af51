# TR08 high-speed EMS maglev vehicle: vertical (heave/pitch) model parameters.
#
# Every entry is {value, unit, source}. The loader checks that each key is
# present, numeric, finite, in the stated unit, and positive where a mass,
# inertia, stiffness, length or similar must be.
#
# Sources:
#   "App. 1"   - Appendix 1 of the paper (../shared/paper/paper.md), as printed.
#   "ERRATA"   - ../shared/paper/ERRATA.md: values that reproduce the paper's own
#                Tables 1 and 2 to 0.05 %; Appendix 1 as printed does not.
#   "Sec. 4"   - Section 4 of the paper (TR08 on the Shanghai line).
#
# Sign conventions (used throughout the project):
#   z (heave) is positive DOWNWARD, so a positive heave of a frame opens its
#   air gaps; theta (pitch) is positive when the front (positive x) goes down.
#   x is positive towards the front; frame 1 and magnet 1 are at the front.

vehicle:
  car_body_mass:            {value: 39000.0,  unit: kg,      source: "App. 1 (m_c; unit misprinted as m)"}
  car_body_pitch_inertia:   {value: 175450.0, unit: kg*m^2,  source: "App. 1 (I_c)"}
  frame_mass:               {value: 3000.0,   unit: kg,      source: "ERRATA (m_b; App. 1 prints 8000)"}
  frame_pitch_inertia:      {value: 2400.0,   unit: kg*m^2,  source: "ERRATA (I_b; App. 1 prints 6500)"}
  secondary_stiffness:      {value: 200000.0,    unit: N/m,     source: "ERRATA (k_s per spring, 2 springs per frame; App. 1 prints 2.05e5)"}
  secondary_damping:        {value: 10000.0,   unit: N*s/m,   source: "App. 1 (c_s per spring)"}
  frame_positions:          {value: [9.288, 3.096, -3.096, -9.288], unit: m, source: "App. 1 (l_cj, j = 1..4)"}
  spring_positions:         {value: [1.548, -1.548],                unit: m, source: "App. 1 (l_bi, i = 1..2)"}
  magnet_positions:         {value: [1.943, 1.153, -1.153, -1.943], unit: m, source: "App. 1 (l_ek, k = 1..4)"}
  gravity:                  {value: 9.8,      unit: m/s^2,   source: "ERRATA (W = m_c g/16 + m_b g/4 = 31237.5 N)"}

magnet:
  permeability:             {value: 1.2566370614359173e-06, unit: N/A^2, source: "App. 1 (mu_0 = 4 pi 1e-7)"}
  nominal_gap:              {value: 0.010,    unit: m,       source: "App. 1 (delta_0)"}
  coil_turns:               {value: 290.0,    unit: "1",     source: "App. 1 (N_m)"}
  coil_resistance:          {value: 0.61,     unit: ohm,     source: "App. 1 (R)"}
  pole_area:                {value: 0.311,    unit: m^2,     source: "App. 1 (A_m)"}

aero:
  frontal_area:             {value: 11.86,    unit: m^2,     source: "Sec. 4 (A_v)"}
  reference_height:         {value: 4.1,      unit: m,       source: "Sec. 4 (L)"}
  air_density:              {value: 1.225,    unit: kg/m^3,  source: "Sec. 2.2 / Sec. 4 (rho)"}

# A train of cars (maglev_core.model.train): the vertical coupler between the rear of car i
# and the front of car i + 1, at x = -e and x = +e from each car body's centre.
train:
  coupler_stiffness:        {value: 1000000.0, unit: N/m,    source: "chosen (issue: A train of cars)"}
  coupler_damping:          {value: 50000.0,  unit: N*s/m,  source: "chosen (issue: A train of cars)"}
  coupler_offset:           {value: 12.5,     unit: m,       source: "chosen (issue: A train of cars): half a car length"}

# Limits of a transient (maglev_core.analysis.event, docs/events.md): the smallest gap an
# aerodynamic event may leave before the verdict says "margin violated" (the stop at gap 0 is
# the hard limit: "contact"), and the chopper's voltage and current limits (null: none).
limits:
  min_allowed_gap:          {value: 0.004,    unit: m,       source: "chosen (issue: unsteady aerodynamic events): 40 % of the nominal gap"}
  voltage_limit:            {value: null,     unit: V,       source: "none: the paper's loop is unlimited"}
  current_limit:            {value: null,     unit: A,       source: "none: the paper's loop is unlimited"}
