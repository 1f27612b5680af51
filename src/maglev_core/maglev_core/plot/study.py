"""Drawings of the design studies: stability maps, robust critical-speed distributions,
sensitivity bars. Imported only by the results' ``plot()`` methods (needs matplotlib)."""
from __future__ import annotations

import numpy as np

from maglev_core.modes import MODES, DYNAMIC, MAGNET_LOCK, STABLE, STATIC
from maglev_core.plot.figures import _axes
from maglev_core.plot.labels import AXIS_LABELS, MODE_STYLE

_MODE_ORDER = MODES
_MODE_FILL = {STABLE: "#e0e0e0", DYNAMIC: "#fcbba1", STATIC: "#c6dbef", MAGNET_LOCK: "#dadaeb"}


def _fixed_text(m):
    fx = {k: v for k, v in m.spec.fixed_dict.items() if k not in dict(m.spec.axes)}
    parts = []
    if m.spec.load_cases is None:
        parts.append(f"C_L = {fx.get('cl', 0):g}, C_θ = {fx.get('cth', 0):g}")
    if m.spec.frame_gains is not None:
        parts.append("frames " + ", ".join("/".join(f"{x:g}" for x in g[:2]) for g in m.spec.frame_gains))
    else:
        for k in ("kp", "kd", "ki"):
            if k in fx and not (k == "ki" and fx[k] == 0):
                parts.append(f"{k} = {fx[k]:g}")
    if "control_rate" in fx:
        parts.append("continuous control" if fx["control_rate"] is None
                     else f"{fx['control_rate']:g} Hz")
    if fx.get("delay_samples"):
        parts.append(f"delay {fx['delay_samples']} T")
    return ", ".join(parts)


def plot_map(m, ax=None, title=None):
    """2-D map: failure-mode regions (filled) and labelled contours of critical speed
    (operating speed in bold when given); 1-D: critical speed against the swept value,
    markers by failure mode (the paper's Figs. 11-15)."""
    if m.spec.load_cases:
        m = m.worst_case()
    names = [a for a, _ in m.spec.axes]
    if len(names) == 1:
        return _plot_cut(m, ax, title)
    import matplotlib.colors as mcolors
    from matplotlib.patches import Patch
    ax = _axes(ax, figsize=(7.5, 5.5))
    x = np.asarray(dict(m.spec.axes)[names[1]], dtype=float)   # last dim on the x axis
    y = np.asarray(dict(m.spec.axes)[names[0]], dtype=float)
    code = m.mode_code.astype(float)
    cmap = mcolors.ListedColormap([_MODE_FILL[k] for k in _MODE_ORDER])
    ax.pcolormesh(x, y, code, cmap=cmap, vmin=-0.5, vmax=3.5, shading="nearest")
    v = m.critical_speed_kmh
    at_rest = np.isfinite(v) & (v == 0.0)
    if at_rest.any() and len(x) > 1 and len(y) > 1:
        ax.contourf(x, y, at_rest.astype(float), levels=[0.5, 1.5], colors="none",
                    hatches=["///"])
    pos = v[np.isfinite(v) & (v > 0)]
    if len(pos) > 3 and len(x) > 1 and len(y) > 1:
        lo, hi = np.percentile(pos, [2, 98])
        levels = _nice_levels(lo, hi)
        levels = levels[levels > 0]
        cs = ax.contour(x, y, v, levels=levels, colors="k", linewidths=0.7)
        ax.clabel(cs, fmt="%.0f", fontsize=8)
        if m.spec.operating_speed_kmh is not None:
            cop = ax.contour(x, y, v, levels=[m.spec.operating_speed_kmh], colors="tab:red",
                             linewidths=2.0)
            ax.clabel(cop, fmt=f"v_op %.0f km/h", fontsize=8)
    present = sorted(set(int(c) for c in np.unique(m.mode_code)))
    handles = [Patch(facecolor=_MODE_FILL[_MODE_ORDER[c]], edgecolor="0.5",
                     label=MODE_STYLE[_MODE_ORDER[c]]["label"]) for c in present]
    if at_rest.any():
        handles.append(Patch(facecolor="none", edgecolor="0.3", hatch="///",
                             label="unstable at rest (critical speed 0)"))
    ax.legend(handles=handles, loc="upper right", fontsize=8, framealpha=0.9,
              title="failure mode (contours: critical speed, km/h)", title_fontsize=8)
    ax.set_xlabel(AXIS_LABELS[names[1]])
    ax.set_ylabel(AXIS_LABELS[names[0]])
    ax.set_title(title or f"Stability map: {_fixed_text(m)}", fontsize=10)
    return ax


def _nice_levels(lo, hi, n=10):
    span = max(hi - lo, 1e-9)
    raw = span / n
    mag = 10 ** np.floor(np.log10(raw))
    step = min((s * mag for s in (1, 2, 2.5, 5, 10) if s * mag >= raw), default=raw)
    return np.arange(np.ceil(lo / step) * step, hi + 0.5 * step, step)


def _plot_cut(m, ax, title):
    ax = _axes(ax)
    name = m.spec.axes[0][0]
    x = np.asarray(m.spec.axes[0][1], dtype=float)
    y = m.critical_speed_kmh
    ax.plot(x, y, color="0.6", lw=1, zorder=1)
    modes = m.mode
    for mode, style in MODE_STYLE.items():
        sel = modes == mode
        if not sel.any():
            continue
        ys = np.full(sel.sum(), m.spec.max_speed_kmh) if mode == STABLE else y[sel]
        ax.scatter(x[sel], ys, zorder=2, s=18, **style)
    if m.spec.operating_speed_kmh is not None:
        ax.axhline(m.spec.operating_speed_kmh, color="tab:red", lw=1, ls="--", label="operating speed")
    ax.set_xlabel(AXIS_LABELS[name])
    ax.set_ylabel("critical speed (km/h)")
    ax.grid(True, alpha=0.3)
    ax.legend(fontsize=8)
    ax.set_title(title or f"Critical speed vs {name}: {_fixed_text(m)}", fontsize=10)
    return ax


def plot_robust(r, kind="cdf", ax=None, title=None):
    """``cdf``: empirical CDF of the critical speed per failure mode; ``hist``: histogram;
    ``sobol``: first/total-order Sobol indices (bars); ``tornado``: elasticities."""
    if kind == "cdf":
        return _plot_cdf(r, ax, title)
    if kind == "hist":
        return _plot_hist(r, ax, title)
    if kind == "sobol":
        return _plot_sobol(r, ax, title)
    if kind == "tornado":
        return _plot_tornado(r, ax, title)
    raise ValueError(f"plot kind must be cdf, hist, sobol or tornado, got {kind!r}")


def _speeds(r):
    v = np.where(np.isnan(r.critical_speed_kmh), r.max_speed_kmh, r.critical_speed_kmh)
    return v


def _plot_cdf(r, ax, title):
    ax = _axes(ax)
    v = np.sort(_speeds(r))
    n = len(v)
    ax.step(v, np.arange(1, n + 1) / n, where="post", color="k", lw=1.5, label=f"all ({n} samples)")
    for mode, style in MODE_STYLE.items():
        sel = r.mode == mode
        if sel.any() and sel.sum() < n:
            vs = np.sort(_speeds(r)[sel])
            ax.step(vs, np.arange(1, len(vs) + 1) / n, where="post", color=style["color"], lw=1,
                    label=f"{style['label']} ({sel.sum()})")
    if r.operating_speed_kmh is not None:
        p = r.failure_probability()
        ax.axvline(r.operating_speed_kmh, color="tab:red", ls="--", lw=1,
                   label=f"v_op {r.operating_speed_kmh:g} km/h: P(fail) = {p['all']['p']:.3g}")
    for q, val in r.quantiles().items():
        if q in ("0.05", "0.5", "0.95"):
            ax.axvline(val, color="0.5", lw=0.6, ls=":")
            ax.text(val, 0.02, f" q{float(q) * 100:g}", rotation=90, fontsize=7, color="0.3")
    ax.set_xlabel("critical speed (km/h)")
    ax.set_ylabel("probability (critical speed <= v)")
    ax.set_ylim(0, 1)
    ax.grid(True, alpha=0.3)
    ax.legend(fontsize=8, loc="upper left")
    ax.set_title(title or "Robust critical speed: empirical CDF", fontsize=10)
    return ax


def _plot_hist(r, ax, title):
    ax = _axes(ax)
    v = _speeds(r)
    bins = np.histogram_bin_edges(v, bins="auto")
    for mode, style in MODE_STYLE.items():
        sel = r.mode == mode
        if sel.any():
            ax.hist(v[sel], bins=bins, color=style["color"], alpha=0.6, label=style["label"])
    ax.set_xlabel("critical speed (km/h)")
    ax.set_ylabel("samples")
    ax.legend(fontsize=8)
    ax.set_title(title or "Robust critical speed: histogram by failure mode", fontsize=10)
    return ax


def _plot_sobol(r, ax, title):
    ax = _axes(ax, figsize=(7, 0.45 * max(4, len(r.sobol["names"])) + 1.2))
    s = r.sobol
    names = list(s["names"])
    order = np.argsort(s["ST"])
    y = np.arange(len(names))
    ax.barh(y + 0.2, np.asarray(s["ST"])[order], 0.4, xerr=np.asarray(s["ST_conf"])[order],
            color="tab:orange", label="total order S_T")
    ax.barh(y - 0.2, np.asarray(s["S1"])[order], 0.4, xerr=np.asarray(s["S1_conf"])[order],
            color="tab:blue", label="first order S_1")
    ax.set_yticks(y, [names[i] for i in order])
    ax.set_xlabel("Sobol index of the critical speed (95 % bootstrap interval)")
    ax.axvline(0, color="k", lw=0.5)
    ax.legend(fontsize=8, loc="lower right")
    ax.set_title(title or "Global sensitivity (Sobol)", fontsize=10)
    return ax


def _plot_tornado(r, ax, title):
    e = r.elasticities
    names = sorted(e, key=lambda k: abs(e[k]))
    ax = _axes(ax, figsize=(7, 0.4 * max(4, len(names)) + 1.2))
    vals = np.array([e[k] for k in names])
    ax.barh(np.arange(len(names)), vals, color=np.where(vals >= 0, "tab:green", "tab:red"))
    ax.set_yticks(np.arange(len(names)), names)
    ax.axvline(0, color="k", lw=0.5)
    ax.set_xlabel("elasticity d ln v* / d ln p at the nominal point")
    ax.set_title(title or "Local sensitivity of the critical speed", fontsize=10)
    return ax


# ---------------------------------------------------------------------------
# outcome maps (maglev outcome-map)
# ---------------------------------------------------------------------------
_OUTCOME_FILL = {"decays": "#c7e9c0", "limit_cycle": "#fdd0a2", "contact": "#cb181d",
                 "drifts": "#9e9ac8", "no_equilibrium": "#d9d9d9", "no_critical_speed": "#f0f0f0"}


def _outcome_label(name):
    return {"speed_kmh": "speed (km/h)", "speed_ratio": "speed / the loop's critical speed",
            **AXIS_LABELS}.get(name, name.replace("_", " "))


def plot_outcome_map(m, title=None):
    """One panel per disturbance. 2-D: outcome regions (filled) and the cycle amplitude's
    contours (mm) where the loop settles on a cycle; 1-D: the amplitude against the swept
    value, markers by outcome, and the contact line at the gap. Returns the figure."""
    import matplotlib.colors as mcolors
    import matplotlib.pyplot as plt
    from matplotlib.patches import Patch
    MAP_OUTCOMES = m.outcome_names
    names = [a for a, _ in m.spec.axes]
    nd = len(m.spec.disturbances_mm)
    fig, axes = plt.subplots(1, nd, figsize=(5.2 * nd + 0.8, 4.6), constrained_layout=True, squeeze=False)
    code = m.arrays["outcome"]
    amp = m.arrays["amplitude"]
    for k, ax in enumerate(axes[0]):
        c, a = code[..., k], amp[..., k]
        if len(names) == 2:
            x = np.asarray(dict(m.spec.axes)[names[1]], dtype=float)
            y = np.asarray(dict(m.spec.axes)[names[0]], dtype=float)
            cmap = mcolors.ListedColormap([_OUTCOME_FILL[o] for o in MAP_OUTCOMES])
            ax.pcolormesh(x, y, c.astype(float), cmap=cmap, vmin=-0.5, vmax=len(MAP_OUTCOMES) - 0.5,
                          shading="nearest")
            cyc = np.where(c == MAP_OUTCOMES.index("limit_cycle"), a, np.nan)
            if np.isfinite(cyc).sum() > 3 and len(x) > 1 and len(y) > 1:
                lo, hi = np.nanmin(cyc), np.nanmax(cyc)
                if hi > lo:
                    cs = ax.contour(x, y, cyc, levels=_nice_levels(lo, hi, 6), colors="0.25", linewidths=0.7)
                    ax.clabel(cs, fmt="%.1f mm", fontsize=7)
            ax.set_xlabel(_outcome_label(names[1]))
            ax.set_ylabel(_outcome_label(names[0]))
        else:
            x = np.asarray(m.spec.axes[0][1], dtype=float)
            for i, o in enumerate(MAP_OUTCOMES):
                sel = c == i
                if not sel.any():
                    continue
                yv = np.where(sel & np.isfinite(a), a, m.nominal_gap_mm if o in ("contact", "drifts") else np.nan)
                ax.plot(x[sel], yv[sel], "o", color=_OUTCOME_FILL[o], mec="0.3", ls="none",
                        label=o.replace("_", " "))
            ax.axhline(m.nominal_gap_mm, color="tab:red", lw=1, label="contact (the nominal gap)")
            ax.set_xlabel(_outcome_label(names[0]))
            ax.set_ylabel("oscillation amplitude (mm)")
            ax.grid(True, alpha=0.3)
            ax.legend(fontsize=7, loc="best")
        ax.set_title(f"initial heave {m.spec.disturbances_mm[k]:g} mm", fontsize=9)
    if len(names) == 2:
        present = sorted(set(int(v) for v in np.unique(code)))
        fig.legend(handles=[Patch(facecolor=_OUTCOME_FILL[MAP_OUTCOMES[i]], edgecolor="0.5",
                                  label=MAP_OUTCOMES[i].replace("_", " ")) for i in present],
                   loc="outside lower center", ncol=len(present), fontsize=8)
    fx = {k: v for k, v in m.spec.fixed_dict.items() if k not in names}
    parts = [f"{k} = {v:g}" for k, v in fx.items() if not (k == "ki" and v == 0)]
    rate = "continuous" if m.spec.control_rate_hz is None else f"{m.spec.control_rate_hz:g} Hz"
    fig.suptitle(title or f"Outcome map: {', '.join(parts)}, {rate}"
                 + (f", delay {m.spec.delay_samples} T" if m.spec.delay_samples else ""), fontsize=10)
    return fig
