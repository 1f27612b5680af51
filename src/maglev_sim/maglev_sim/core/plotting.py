"""Matplotlib drawings of the analysis results (Agg backend, report quality).

Only imported by the results' ``plot()`` methods, so the core stays fast to
import.
"""
from __future__ import annotations

import numpy as np

MODE_STYLE = {
    "dynamic_instability": dict(marker="o", color="tab:red", label="dynamic instability"),
    "static_instability": dict(marker="s", color="tab:blue", label="static instability"),
    "magnet_lock": dict(marker="^", color="tab:purple", label="magnet lock (F_m0 <= 0)"),
    "stable": dict(marker="x", color="tab:gray", label="stable up to max speed"),
}

_UNITS = {"kp": "k_p (V/m)", "kd": "k_d (V·s/m)", "ki": "k_i (V/(m·s))",
          "control_rate_hz": "control rate (Hz)"}


def _pyplot():
    import matplotlib
    if matplotlib.get_backend().lower() != "agg":
        matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    return plt


def _axes(ax, figsize=(7, 4.5)):
    plt = _pyplot()
    if ax is None:
        fig, ax = plt.subplots(figsize=figsize, constrained_layout=True)
    return ax


def _load_text(cl, cth, gains, rate):
    s = f"C_L = {cl:g}, C_θ = {cth:g}, k_p = {gains.kp:g}, k_d = {gains.kd:g}"
    if gains.ki:
        s += f", k_i = {gains.ki:g}"
    s += ", continuous control" if not rate else f", sampled at {rate:g} Hz"
    return s


def plot_sweep(result, ax=None, title=None):
    ax = _axes(ax)
    x = np.array(result.values)
    y = np.array([np.nan if r.critical_speed_kmh is None else r.critical_speed_kmh
                  for r in result.results])
    ax.plot(x, y, color="0.6", lw=1, zorder=1)
    for mode, style in MODE_STYLE.items():
        sel = np.array([r.mode == mode for r in result.results])
        if mode == "stable":
            if sel.any():
                ys = np.full(sel.sum(), result.results[0].max_speed_kmh)
                ax.scatter(x[sel], ys, zorder=2, **style)
            continue
        if sel.any():
            ax.scatter(x[sel], y[sel], zorder=2, **style)
    r0 = result.results[0]
    ax.set_xlabel(_UNITS.get(result.parameter, result.parameter))
    ax.set_ylabel("critical speed (km/h)")
    ax.grid(True, alpha=0.3)
    ax.legend(loc="best")
    ax.set_title(title or f"Critical speed vs {result.parameter}\n"
                 + _load_text(r0.cl, r0.cth, r0.gains, r0.control_rate_hz), fontsize=9)
    return ax


def plot_locus(result, kind="locus", ax=None, title=None):
    plt = _pyplot()
    ax = _axes(ax)
    text = _load_text(result.cl, result.cth, result.gains, result.control_rate_hz)
    if kind == "max_real":
        ax.plot(result.speeds_kmh, result.largest_real_part, color="tab:red")
        ax.axhline(0.0, color="k", lw=0.8)
        ax.set_xlabel("speed (km/h)")
        ax.set_ylabel("largest real part of the eigenvalues (1/s)")
        ax.set_title(title or "Largest real part vs speed\n" + text, fontsize=9)
    elif kind == "locus":
        lam = result.eigenvalues
        v = np.repeat(result.speeds_kmh[:, None], lam.shape[1], axis=1)
        ok = np.isfinite(lam)
        sc = ax.scatter(lam.real[ok], lam.imag[ok], c=v[ok], s=6, cmap="viridis")
        cb = plt.colorbar(sc, ax=ax)
        cb.set_label("speed (km/h)")
        ax.axvline(0.0, color="k", lw=0.8)
        ax.set_xlabel("real part (1/s)")
        ax.set_ylabel("imaginary part (rad/s)")
        ax.set_title(title or "Root locus vs speed\n" + text, fontsize=9)
    else:
        raise ValueError(f"unknown plot kind {kind!r} (locus or max_real)")
    ax.grid(True, alpha=0.3)
    return ax


def plot_time_response(result, magnets=(5,), ax=None, title=None):
    ax = _axes(ax)
    for m in magnets:
        name = m if isinstance(m, str) else result.names[int(m) - 1]
        idx = result.names.index(name)
        label = f"magnet {idx + 1} ({name})"
        ax.plot(result.t, result.gap[:, idx] * 1e3, label=label)
    ax.set_xlabel("time (s)")
    ax.set_ylabel("gap fluctuation (mm)")
    ax.grid(True, alpha=0.3)
    ax.legend(loc="best")
    ax.set_title(title or f"Gap fluctuation at {result.speed_kmh:g} km/h\n"
                 + _load_text(result.cl, result.cth, result.gains, result.control_rate_hz),
                 fontsize=9)
    return ax


def save(ax, path):
    ax.figure.savefig(path, dpi=150)
    _pyplot().close(ax.figure)
