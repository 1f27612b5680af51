"""Matplotlib drawings of the analysis results (report quality).

Only imported by the results' ``plot()`` methods, so the core stays fast to
import. The backend is matplotlib's choice (Agg where there is no display, inline in a
notebook); nothing here forces one.
"""
from __future__ import annotations

import numpy as np

from maglev_core.modes import STABLE
from maglev_core.plot.labels import MODE_STYLE, SWEEP_LABELS

def _pyplot():
    import matplotlib.pyplot as plt
    return plt


def _axes(ax, figsize=(7, 4.5)):
    plt = _pyplot()
    if ax is None:
        fig, ax = plt.subplots(figsize=figsize, constrained_layout=True)
    return ax


def _load_text(cl, cth, gains, rate, delay_samples=0):
    from maglev_core.model import Gains, simplify_gains
    g = simplify_gains(gains)
    if isinstance(g, Gains):
        s = f"C_L = {cl:g}, C_θ = {cth:g}, k_p = {g.kp:g}, k_d = {g.kd:g}"
        if g.ki:
            s += f", k_i = {g.ki:g}"
    else:
        s = f"C_L = {cl:g}, C_θ = {cth:g}, gains {g}"
    s += ", continuous control" if not rate else f", sampled at {rate:g} Hz"
    if delay_samples:
        s += f", delay {delay_samples} T"
    return s


def plot_sweep(result, ax=None, title=None):
    ax = _axes(ax)
    x = np.array(result.values)
    y = np.array([np.nan if r.critical_speed_kmh is None else r.critical_speed_kmh
                  for r in result.results])
    ax.plot(x, y, color="0.6", lw=1, zorder=1)
    for mode, style in MODE_STYLE.items():
        sel = np.array([r.mode == mode for r in result.results])
        if mode == STABLE:
            if sel.any():
                ys = np.full(sel.sum(), result.results[0].max_speed_kmh)
                ax.scatter(x[sel], ys, zorder=2, **style)
            continue
        if sel.any():
            ax.scatter(x[sel], y[sel], zorder=2, **style)
    r0 = result.results[0]
    ax.set_xlabel(SWEEP_LABELS.get(result.parameter, result.parameter))
    ax.set_ylabel("critical speed (km/h)")
    ax.grid(True, alpha=0.3)
    ax.legend(loc="best")
    ax.set_title(title or f"Critical speed vs {result.parameter}\n"
                 + _load_text(r0.cl, r0.cth, r0.gains, r0.control_rate_hz, r0.delay_samples), fontsize=9)
    return ax


def plot_locus(result, kind="locus", ax=None, title=None):
    plt = _pyplot()
    ax = _axes(ax)
    text = _load_text(result.cl, result.cth, result.gains, result.control_rate_hz,
                      getattr(result, 'delay_samples', 0))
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
                 + _load_text(result.cl, result.cth, result.gains, result.control_rate_hz,
                      getattr(result, 'delay_samples', 0)),
                 fontsize=9)
    return ax


def plot_event_response(result, magnets=None, axes=None, title=None):
    """Gaps (with the allowed minimum), coil currents and voltages over an event; by default the
    worst magnet and its frame's others."""
    plt = _pyplot()
    if axes is None:
        fig, axes = plt.subplots(3, 1, figsize=(7, 7.5), sharex=True, constrained_layout=True)
    if magnets is None:
        w = result.worst_magnet
        j = (w - 1) // 4
        magnets = [4 * j + k for k in range(1, 5)]
    for m in magnets:
        idx = (result.names.index(m) if isinstance(m, str) else int(m) - 1)
        label = f"magnet {idx + 1} ({result.names[idx]})"
        axes[0].plot(result.t, result.gap[:, idx] * 1e3, label=label)
        axes[1].plot(result.t, result.current[:, idx], label=label)
        axes[2].plot(result.t, result.voltage[:, idx], label=label)
    axes[0].axhline(result.min_allowed_gap * 1e3, color="tab:red", ls="--", lw=1,
                    label="minimum allowed gap")
    axes[0].axhline(0.0, color="k", lw=1)
    axes[0].set_ylabel("gap (mm)")
    axes[1].set_ylabel("coil current (A)")
    axes[2].set_ylabel("coil voltage (V)")
    axes[2].set_xlabel("time (s)")
    for ax in axes:
        ax.grid(True, alpha=0.3)
    axes[0].legend(loc="best", fontsize=8)
    rate = f"{result.control_rate_hz:g} Hz control" if result.control_rate_hz else "continuous control"
    axes[0].set_title(title or f"{', '.join(e.name or e.shape for e in result.events)} at "
                      f"{result.speed_kmh:g} km/h, C_L = {result.cl:g}, C_θ = {result.cth:g}, "
                      f"{result.plant} plant, {rate}: {result.verdict}", fontsize=9)
    return axes[0]


def plot_beyond(result, ax=None, title=None):
    """The bifurcation diagram: each run's cycle amplitude (or its contact) against speed, the
    critical speed and the contact line at the gap."""
    ax = _axes(ax)
    marks = {"decays": ("o", "tab:green"), "limit_cycle": ("s", "tab:orange"),
             "contact": ("x", "tab:red"), "drifts": ("v", "tab:purple")}
    gap_mm = None
    for kind, (m, c) in marks.items():
        pts = [p for p in result.points if p.outcome == kind]
        if not pts:
            continue
        y = [p.amplitude_mm if p.outcome in ("decays", "limit_cycle") and p.amplitude_mm is not None
             else float("nan") for p in pts]
        if kind in ("contact", "drifts"):
            from maglev_core.model import load_vehicle_params
            gap_mm = gap_mm or 1e3 * load_vehicle_params().delta0
            y = [gap_mm] * len(pts)
        ax.plot([p.speed_kmh for p in pts], y, m, color=c, label=kind.replace("_", " "), ls="none")
    if result.critical_speed_kmh:
        ax.axvline(result.critical_speed_kmh, color="k", ls="--", lw=1, label="critical speed")
    ax.axhline(gap_mm or 10.0, color="tab:red", lw=1, label="contact (the nominal gap)")
    ax.set_xlabel("speed (km/h)")
    ax.set_ylabel("oscillation amplitude (mm)")
    ax.grid(True, alpha=0.3)
    ax.legend(loc="best", fontsize=8)
    rate = "continuous" if result.control_rate_hz is None else f"{result.control_rate_hz:g} Hz"
    ax.set_title(title or f"Past the boundary: {result.bifurcation} ({rate})", fontsize=9)
    return ax


def save(ax, path):
    ax.figure.savefig(path, dpi=150)
    _pyplot().close(ax.figure)


# ---------------------------------------------------------------------------
# recorded runs (maglev analyze)
# ---------------------------------------------------------------------------
def _minmax(t, y, bins=1500):
    """Min/max decimation: keeps every peak of an oscillation, ~2*bins points."""
    n = len(t)
    if n <= 2 * bins:
        return t, y
    k = n // bins
    m = k * bins
    yt = y[:m].reshape(bins, k)
    tt = t[:m].reshape(bins, k)
    lo, hi = yt.argmin(axis=1), yt.argmax(axis=1)
    first = np.minimum(lo, hi)
    second = np.maximum(lo, hi)
    r = np.arange(bins)
    ts = np.column_stack([tt[r, first], tt[r, second]]).ravel()
    ys = np.column_stack([yt[r, first], yt[r, second]]).ravel()
    return np.concatenate([ts, t[m:]]), np.concatenate([ys, y[m:]])


def plot_log_magnets(t, values, names, ylabel, title, scale=1.0, offset=None, onset_s=None):
    """Time histories of all 16 magnets, like Figs. 3, 5, 6 and 10: one axes per
    maglev frame (rows: frames 1-4), one line per magnet k = 1..4 with the
    paper's magnet number n = 4(j-1)+k in the legend. Returns the figure."""
    plt = _pyplot()
    # a fixed layout: constrained_layout doubles the time to save
    fig, axes = plt.subplots(4, 1, figsize=(11, 9.5), sharex=True)
    fig.subplots_adjust(left=0.08, right=0.86, bottom=0.06, top=0.93, hspace=0.22)
    v = np.asarray(values, float)
    if offset is not None:
        v = v - np.asarray(offset, float)
    t = np.asarray(t, float)
    colors = ("tab:blue", "tab:orange", "tab:green", "tab:red")
    for j, ax in enumerate(axes):
        for k in range(4):
            i = 4 * j + k
            if i >= v.shape[1]:
                continue
            tt, yy = _minmax(t, v[:, i] * scale)
            ax.plot(tt, yy, lw=0.7, color=colors[k], label=f"magnet {i + 1} ({names[i]})")
        if onset_s is not None:
            ax.axvline(onset_s, color="k", lw=0.8, ls="--")
        ax.set_ylabel(f"frame {j + 1}\n{ylabel}", fontsize=9)
        ax.grid(True, alpha=0.3)
        ax.legend(loc="upper left", bbox_to_anchor=(1.005, 1.0), fontsize=8, frameon=False)
    axes[-1].set_xlabel("sim time (s)")
    fig.suptitle(title + ("" if onset_s is None else f"  (dashed: onset at {onset_s:.2f} s)"), fontsize=10)
    return fig


def plot_log_speed_aero(t_speed, speed_mps, t_aero, lift_n, moment_nm, title=""):
    """Speed (km/h), lift (kN) and pitching moment (kN m) over sim time."""
    plt = _pyplot()
    fig, axes = plt.subplots(3, 1, figsize=(8, 7), sharex=True, constrained_layout=True)
    for ax, (tt, y, lab) in zip(axes, ((t_speed, np.asarray(speed_mps) * 3.6, "speed (km/h)"),
                                       (t_aero, np.asarray(lift_n) * 1e-3, "lift F_Az (kN)"),
                                       (t_aero, np.asarray(moment_nm) * 1e-3, "pitching moment (kN·m)"))):
        if len(tt):
            ax.step(tt, y, where="post", lw=1)
        else:
            ax.text(0.5, 0.5, "not in the log", ha="center", va="center", transform=ax.transAxes)
        ax.set_ylabel(lab)
        ax.grid(True, alpha=0.3)
    axes[-1].set_xlabel("sim time (s)")
    fig.suptitle(title or "Speed and aerodynamic load", fontsize=10)
    return fig


def plot_log_eigenvalues(t_eig, eigenvalues, speed_kmh=None, title=""):
    """The monitor's eigenvalue track: largest real part over time (left) and the
    eigenvalues in the complex plane coloured by sim time (right)."""
    plt = _pyplot()
    fig, (a1, a2) = plt.subplots(1, 2, figsize=(12, 4.5), constrained_layout=True)
    lead = np.array([np.max(e.real) if len(e) else np.nan for e in eigenvalues])
    x = np.asarray(t_eig if speed_kmh is None else speed_kmh, float)
    a1.plot(x, lead, ".-", ms=3, lw=0.8)
    a1.axhline(0.0, color="k", lw=0.8)
    a1.set_xlabel("sim time (s)" if speed_kmh is None else "speed (km/h)")
    a1.set_ylabel("largest real part (1/s)")
    a1.grid(True, alpha=0.3)
    if eigenvalues:
        re = np.concatenate([e.real for e in eigenvalues])
        im = np.concatenate([e.imag for e in eigenvalues])
        c = np.concatenate([np.full(len(e), tt) for e, tt in zip(eigenvalues, t_eig)])
        near = re > -60.0     # the slow modes that decide stability
        sc = a2.scatter(re[near], im[near] / (2 * np.pi), c=c[near], s=4, cmap="viridis")
        fig.colorbar(sc, ax=a2, label="sim time (s)")
    a2.axvline(0.0, color="k", lw=0.8)
    a2.set_xlabel("real part (1/s)")
    a2.set_ylabel("imaginary part / 2π (Hz)")
    a2.grid(True, alpha=0.3)
    fig.suptitle(title or "Closed-loop eigenvalues reported by the monitor", fontsize=10)
    return fig


def save_figure(fig, path, dpi=110):
    fig.savefig(path, dpi=dpi)
    _pyplot().close(fig)
