"""Drawings of the ride results of :mod:`maglev_core.ride.quality` (imported by their ``plot()``)."""
from __future__ import annotations

import numpy as np

from maglev_core.plot.figures import _axes


def plot_frf(frf, ax=None, title=None):
    """|H(f)| of profile -> car-body acceleration at each point."""
    ax = _axes(ax)
    for name, H in frf.H.items():
        ax.loglog(frf.freq_hz, np.abs(H), label=f"{name} (x = {frf.positions[name]:+.2f} m)")
    ax.set_xlabel("frequency (Hz)")
    ax.set_ylabel("|acceleration / profile amplitude| (m/s² per m)")
    rate = "continuous" if not frf.control_rate_hz else f"{frf.control_rate_hz:g} Hz, delay {frf.delay_samples}"
    ax.set_title(title or f"guideway → car-body acceleration at {frf.speed_kmh:g} km/h ({rate})")
    ax.grid(True, which="both", alpha=0.3)
    ax.legend()
    return ax


def plot_accel_psd(rows, ax=None, title=None, point="centre"):
    """Car-body acceleration PSD, one curve per speed."""
    ax = _axes(ax)
    for r in rows:
        if not r.stable:
            continue
        ix = r.indices[point]
        ax.loglog(r.freq_hz, r.psd[point], lw=1,
                  label=f"{r.speed_kmh:g} km/h: RMS {ix.accel_rms_mps2:.3f} m/s², W_z {ix.sperling_wz:.2f}")
    ax.set_xlabel("frequency (Hz)")
    ax.set_ylabel("acceleration PSD ((m/s²)²/Hz)")
    first = rows[0] if rows else None
    ax.set_title(title or f"car-body acceleration at the {point}"
                 + (f", {first.spectrum} spectrum, {first.band_m[0]:g}–{first.band_m[1]:g} m" if first else ""))
    ax.grid(True, which="both", alpha=0.3)
    if rows:
        ax.legend(fontsize=8)
    return ax


def plot_wz_vs_speed(table, ax=None, title=None, point="centre"):
    """Sperling W_z (and ISO a_w on a second axis) against speed, the critical speed marked."""
    ax = _axes(ax)
    v = np.array([r.speed_kmh for r in table.rows])
    wz = np.array([np.nan if r.indices[point] is None else r.indices[point].sperling_wz for r in table.rows])
    aw = np.array([np.nan if r.indices[point] is None else r.indices[point].iso_aw_mps2 for r in table.rows])
    ax.plot(v, wz, "o-", color="tab:blue", label=f"Sperling W_z ({point})")
    ax.set_xlabel("speed (km/h)")
    ax.set_ylabel("Sperling W_z")
    ax2 = ax.twinx()
    ax2.plot(v, aw, "s--", color="tab:green", ms=4, label="ISO 2631-1 a_w")
    ax2.set_ylabel("ISO 2631-1 a_w (m/s²)")
    vc = table.critical_speed_kmh
    if vc is not None:
        ax.axvline(vc, color="tab:red", ls=":", lw=2,
                   label=f"critical speed {vc:.1f} km/h ({str(getattr(table.critical, 'mode', '')).replace('_', ' ')})")
    for level, txt in ((2.5, "very good"), (2.75, "good"), (3.0, "satisfactory")):
        ax.axhline(level, color="0.8", lw=0.8)
        ax.text(v.min() if len(v) else 0, level, txt, fontsize=7, va="bottom", color="0.5")
    h1, l1 = ax.get_legend_handles_labels()
    h2, l2 = ax2.get_legend_handles_labels()
    ax.legend(h1 + h2, l1 + l2, fontsize=8, loc="upper left")
    rate = "continuous" if not table.control_rate_hz else f"{table.control_rate_hz:g} Hz"
    ax.set_title(title or f"ride over the {table.spectrum} guideway ({table.band_m[0]:g}–{table.band_m[1]:g} m), "
                          f"C_L = {table.cl:g}, C_θ = {table.cth:g}, {rate}")
    ax.grid(True, alpha=0.3)
    return ax


def plot_ride_time(res, point="centre", ax=None, title=None):
    ax = _axes(ax)
    ax.plot(res.t, res.accel[point], lw=0.8)
    ax.set_xlabel("time (s)")
    ax.set_ylabel(f"car-body acceleration at the {point} (m/s², down +)")
    ax.set_title(title or f"response to the guideway at {res.speed_kmh:g} km/h")
    ax.grid(True, alpha=0.3)
    return ax
