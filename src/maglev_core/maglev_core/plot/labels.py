"""The words and styles of every figure: failure modes, axes of sweeps and maps."""
from maglev_core.modes import DYNAMIC, MAGNET_LOCK, STABLE, STATIC

#: marker, colour and legend text of each failure mode
MODE_STYLE = {
    DYNAMIC: dict(marker="o", color="tab:red", label="dynamic instability"),
    STATIC: dict(marker="s", color="tab:blue", label="static instability"),
    MAGNET_LOCK: dict(marker="^", color="tab:purple", label="magnet lock (F_m0 <= 0)"),
    STABLE: dict(marker="x", color="tab:gray", label="stable up to max speed"),
}

#: axis labels of a sweep's parameter
SWEEP_LABELS = {"kp": "k_p (V/m)", "kd": "k_d (V·s/m)", "ki": "k_i (V/(m·s))",
                "control_rate_hz": "control rate (Hz)", "delay_samples": "computation delay (samples)"}

#: axis labels of a map's axes (maglev_core.study.maps.MAP_AXES)
AXIS_LABELS = {"kp": "$k_p$ (V/m)", "kd": "$k_d$ (V s/m)", "ki": "$k_i$ (V/(m s))",
               "control_rate": "control rate (Hz)", "delay_samples": "delay (samples)",
               "cl": "$C_L$", "cth": r"$C_\theta$"}
