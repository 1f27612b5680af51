"""Critical speeds of the degraded vehicle: a table with each single magnet out.

The search is :class:`maglev_core.analysis.search.CriticalSpeedSolver` with ``magnets_out``
(the reported rule of :mod:`maglev_core.model.degraded`: a frame's remaining magnets share its
load, every gap at delta0). :func:`single_magnet_table` runs it for every magnet of the vehicle
and every load case of :data:`DEFAULT_LOAD_CASES`, beside the healthy vehicle's.
"""
from __future__ import annotations

from dataclasses import dataclass

from maglev_core.model import Gains
from maglev_core.model.params import VehicleParams
from maglev_core.modes import DYNAMIC, MAGNET_LOCK, STABLE, STATIC

#: the default load cases (C_L, C_theta) of the degraded table: the demo's lift (C_L = 0.6,
#: the launch default) and unit lift and pitching moment of either sign (Tables 1 and 2's middle)
DEFAULT_LOAD_CASES = ((0.6, 0.0), (1.0, 0.0), (-1.0, 0.0), (0.0, 1.0), (0.0, -1.0))

_ABBREV = {DYNAMIC: "dyn", STATIC: "sta", MAGNET_LOCK: "lock", STABLE: "-"}


@dataclass(frozen=True)
class DegradedTable:
    """Critical speed per magnet out (rows: ``none``, then f1m1 ... f4m4) and load case.

    Attributes
    ----------
    load_cases : (C_L, C_theta) of each column
    rows : list of (magnet out or ``"none"``, list of :class:`CriticalSpeed`, one per load case)
    gains, control_rate_hz, delay_samples : the loop's
    """

    load_cases: tuple
    rows: list
    gains: object
    control_rate_hz: float | None
    delay_samples: int

    def to_dicts(self) -> list:
        """One JSON row per (magnet out, load case): the fields of ``maglev critical --json``."""
        out = []
        for magnet, results in self.rows:
            for r in results:
                d = r.to_dict()
                d["magnet_out"] = magnet
                out.append(d)
        return out

    def format(self) -> str:
        head = "magnet out " + "".join(f"{f'C_L {cl:g} C_th {cth:g}':>20}" for cl, cth in self.load_cases)
        lines = [head]
        for magnet, results in self.rows:
            cells = []
            for r in results:
                v = "stable" if r.critical_speed_kmh is None else f"{r.critical_speed_kmh:.1f}"
                cells.append(f"{v + ' ' + _ABBREV[r.mode]:>20}")
            lines.append(f"{magnet:<11}" + "".join(cells))
        rate = (f"sampled at {self.control_rate_hz:g} Hz" if self.control_rate_hz else "continuous control")
        g = self.gains
        gtext = f"kp = {g.kp:g}, kd = {g.kd:g}, ki = {g.ki:g}" if isinstance(g, Gains) else str(g)
        lines.append(f"critical speed km/h and mode (dyn / sta / lock); {gtext}; {rate}"
                     + (f", delay {self.delay_samples}" if self.delay_samples else "")
                     + "; a frame's remaining magnets share its load (reported rule, docs/faults.md)")
        return "\n".join(lines)

    def plot(self, ax=None):
        """Bars of the critical speed per magnet out, one group per load case."""
        import matplotlib.pyplot as plt
        import numpy as np
        if ax is None:
            _, ax = plt.subplots(figsize=(10, 4))
        names = [m for m, _ in self.rows]
        w = 0.8 / len(self.load_cases)
        for c, (cl, cth) in enumerate(self.load_cases):
            v = [np.nan if res[c].critical_speed_kmh is None else res[c].critical_speed_kmh
                 for _, res in self.rows]
            ax.bar(np.arange(len(names)) + c * w, v, w, label=f"C_L {cl:g}, C_theta {cth:g}")
        ax.set_xticks(np.arange(len(names)) + 0.4 - w / 2, names, rotation=60)
        ax.set_ylabel("critical speed (km/h)")
        ax.legend(fontsize="small")
        return ax


def single_magnet_table(params: VehicleParams, gains, control_rate_hz: float | None = None,
                        delay_samples: int = 0, load_cases=DEFAULT_LOAD_CASES,
                        max_speed_kmh: float | None = None) -> DegradedTable:
    """The critical speed with each single magnet out (and none), for every load case."""
    from maglev_core.analysis.search import CriticalSpeedSolver
    opts = {} if max_speed_kmh is None else {"max_speed_kmh": max_speed_kmh}
    rows = []
    for magnet in ["none"] + list(params.magnet_names()):
        solver = CriticalSpeedSolver(params, magnets_out=() if magnet == "none" else (magnet,), **opts)
        rows.append((magnet, [solver.critical_speed(cl, cth, gains, control_rate_hz, delay_samples)
                              for cl, cth in load_cases]))
    return DegradedTable(tuple(load_cases), rows, gains, control_rate_hz or None, int(delay_samples))
