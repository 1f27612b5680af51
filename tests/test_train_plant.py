"""The nonlinear train (maglev_core.model.train_plant): its equilibrium is the linear train's
operating point, and its boundary is the linear train's critical speed (issue 21)."""
import numpy as np
import pytest

from maglev_core import model
from maglev_core.analysis.train import train_critical_speed
from maglev_core.model import Gains
from maglev_core.model.params import load_vehicle_params
from maglev_core.model.train import train_from
from maglev_core.model.train_plant import TrainPlant

P = load_vehicle_params()
G = Gains(1800.0, 200.0)
PAPER_CARS = [(0.6, 1.0), (0.1, 0.035), (0.35, 0.78)]


def _pd_run(train, speed_kmh, duration_s, dz=0.0, rate=1000.0):
    """The nonlinear train under the PD law with each car's feedforward R I0 (of its effective
    load), sampled at ``rate``; the largest gap deviation of every step."""
    plant = TrainPlant(P, train)
    plant.reset(speed_kmh / 3.6, {"z_b1": dz} if dz else None)
    ff = np.concatenate([P.R * np.nan_to_num(model.equilibrium(P, ld).current.reshape(-1))
                         for ld in train.loads(P, speed_kmh / 3.6)])
    T = 1.0 / rate
    dev = np.empty(int(round(duration_s / T)))
    for k in range(len(dev)):
        plant.step(ff + G.kp * (plant.gaps() - P.delta0) + G.kd * plant.gap_rates(), T)
        dev[k] = np.abs(plant.gaps() - P.delta0).max()
    return dev


def test_the_nonlinear_train_carries_each_cars_effective_load():
    """A lift on the front car only, couplers on: once the nonlinear train has settled (8 s at
    300 km/h), each car's 16 magnet forces (Eq. 5 from its currents and gaps) sum to its weight
    less its *effective* lift, the load the linear train linearises at, within 1e-6; the
    uncoupled cars' loads are 0.1 to 0.8 % off, so the check sees the couplers' static forces."""
    tr = train_from(P, [(0.6, 0.0), (0.0, 0.0), (0.0, 0.0)])
    v = 300.0 / 3.6
    plant = TrainPlant(P, tr)
    plant.reset(v)
    ff = np.concatenate([P.R * np.nan_to_num(model.equilibrium(P, ld).current.reshape(-1))
                         for ld in tr.loads(P, v)])
    for _ in range(8000):
        plant.step(ff + G.kp * (plant.gaps() - P.delta0) + G.kd * plant.gap_rates(), 1e-3)
    F = P.force_constant * (plant.currents() / plant.gaps()) ** 2
    q = model.dynamic_pressure(P, v)
    W = P.m_c * P.g + 4 * P.m_b * P.g
    eff = tr.effective_coefficients(P)
    for i in range(3):
        total = F[16 * i:16 * (i + 1)].sum()
        assert total == pytest.approx(W - eff[i, 0] * q * P.A_v, rel=1e-6), i
        assert abs(total / (W - tr.cars[i][0] * q * P.A_v) - 1) > 1e-3, i


@pytest.mark.parametrize("factor,grows", [(0.97, False), (1.03, True)])
def test_the_nonlinear_train_turns_unstable_at_the_linear_trains_critical_speed(factor, grows):
    """The paper's three cars at 1 kHz: the 0.1 mm disturbance decays at 0.97 v*_T and grows at
    1.03 v*_T (v*_T the linear train's sampled critical speed): the growth of the gap envelope
    over the last 6 s of 12 s has the sign the linear model predicts."""
    tr = train_from(P, PAPER_CARS)
    v = train_critical_speed(P, tr, G, 1000.0).critical_speed_kmh
    dev = _pd_run(tr, factor * v, 12.0, dz=1e-4)
    last = dev[len(dev) // 2:]
    q = len(last) // 4
    peaks = [last[i * q:(i + 1) * q].max() for i in range(4)]
    growth = np.polyfit(np.arange(4) * q * 1e-3, np.log(peaks), 1)[0]
    assert (growth > 0) == grows, (factor, growth, peaks)
    assert abs(growth) > 0.005
