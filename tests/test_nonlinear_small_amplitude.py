"""Consistent with the linear model (issue 25, part 2): at small amplitude the core's nonlinear plant
closed by the frame laws at 1 kHz (the loop the ROS nodes close) grows or decays as the linear
sampled loop's least stable eigenvalue says, for the dynamic and the static mode.

Checked: the growth rate and frequency of the dominant mode fitted (Prony, analysis.observe) to the
nonlinear gaps after a 1 um heave of frame 1, over 2..8 s, at 0.98 and 1.02 of the 1 kHz critical
speed v*_T, against log(z)/T of the reduced loop: within 2 % (the issue's tolerance; they agree
to about 1 %); and the speed where the measured growth rate crosses zero (linear between the
two speeds) equals v*_T within 0.5 %."""
import numpy as np
import pytest

from maglev_core import model
from maglev_core.analysis.eigen import loop_eigenvalues
from maglev_core.analysis.event import nonlinear_response
from maglev_core.analysis.observe import dominant_mode
from maglev_core.analysis.search import CriticalSpeedSolver
from maglev_core.model import Gains, load_vehicle_params

P = load_vehicle_params()


@pytest.mark.parametrize("cl,kp,kd,mode", [(0.6, 1800, 200, "dynamic_instability"),
                                           (-0.6, 1400, 160, "static_instability")],
                         ids=["dynamic", "static"])
def test_small_amplitude_growth_is_the_linear_eigenvalue(cl, kp, kd, mode):
    g = Gains(kp, kd)
    crit = CriticalSpeedSolver(P).critical_speed(cl, 0.0, g, 1000)
    assert crit.mode == mode
    rates = []
    for fac in (0.98, 1.02):
        v = crit.critical_speed_kmh * fac
        eq = model.equilibrium(P, model.aero_load(P, v / 3.6, cl, 0.0))
        lam, _ = loop_eigenvalues(P, eq.k_i, eq.k_c, g, 1e-3)
        lin = lam[int(np.argmax(lam.real))]
        r = nonlinear_response(P, v, cl, 0.0, g, 1000.0, 8.0, {"z_b1": 1e-6})
        sel = r.t > 2.0
        est = dominant_mode(r.t[sel], r.gap[sel] - P.delta0)
        assert est.growth_rate_per_s == pytest.approx(lin.real, rel=0.02)
        f_lin = abs(lin.imag) / (2 * np.pi)
        if mode == "dynamic_instability":
            assert est.frequency_hz == pytest.approx(f_lin, rel=0.02)
        else:
            assert est.frequency_hz < 0.05 and f_lin < 0.05           # a real root: a drift
        assert (est.growth_rate_per_s > 0) == (fac > 1)
        rates.append((v, est.growth_rate_per_s))
    (v0, r0), (v1, r1) = rates
    v_cross = v0 + (v1 - v0) * (0.0 - r0) / (r1 - r0)
    assert v_cross == pytest.approx(crit.critical_speed_kmh, rel=0.005)
