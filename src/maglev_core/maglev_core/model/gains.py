"""Gap feedback gains of Eq. (11): uniform (:class:`Gains`) or per magnet (:class:`LoopGains`)."""
from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from maglev_core.model.params import N_MAGNETS


@dataclass(frozen=True)
class Gains:
    """Gap feedback gains of Eq. (11), per magnet.

    u_jk = kp s_jk + kd ds_jk/dt (+ ki * integral of s_jk), voltages relative
    to the equilibrium voltage R I0,jk.

    Attributes
    ----------
    kp : float   position gain, V/m
    kd : float   velocity gain, V s/m
    ki : float   integral gain, V/(m s); 0 means PD (the paper's loop)
    """

    kp: float
    kd: float
    ki: float = 0.0

    def __post_init__(self):
        for name in ("kp", "kd", "ki"):
            v = getattr(self, name)
            if isinstance(v, bool) or not isinstance(v, (int, float, np.floating, np.integer)):
                raise ValueError(f"gain {name} must be a number, got {v!r}")
            if not math.isfinite(float(v)):
                raise ValueError(f"gain {name} must be finite, got {v!r}")
            object.__setattr__(self, name, float(v))

    @property
    def has_integral(self) -> bool:
        return self.ki != 0.0


def _finite(name, v):
    if isinstance(v, bool) or not isinstance(v, (int, float, np.floating, np.integer)):
        raise ValueError(f"gain {name} must be a number, got {v!r}")
    if not math.isfinite(float(v)):
        raise ValueError(f"gain {name} must be finite, got {v!r}")
    return float(v)


@dataclass(frozen=True)
class LoopGains:
    """Gap feedback gains of every magnet of the vehicle (Eq. 11 per magnet).

    u_jk = kp_jk s_jk + kd_jk ds_jk/dt (+ ki_jk * integral of s_jk). A real vehicle's
    frames are often tuned apart (``ros2 param set /maglev_pd_frame1 kp ...`` does exactly
    that); uniform gains are the short form :class:`Gains`, and every function of the core
    takes either. A LoopGains whose 16 magnets share one set of gains gives exactly the
    numbers of that :class:`Gains`.

    Attributes
    ----------
    kp, kd, ki : tuple of 16 floats, magnet order f1m1 .. f4m4 (Eq. 16); V/m, V s/m, V/(m s)
    """

    kp: tuple
    kd: tuple
    ki: tuple

    def __post_init__(self):
        for name in ("kp", "kd", "ki"):
            v = getattr(self, name)
            try:
                vals = tuple(_finite(f"{name}[{i}]", x) for i, x in enumerate(v))
            except TypeError:
                raise ValueError(f"gains {name}: expected {N_MAGNETS} numbers, got {v!r}") from None
            if len(vals) != N_MAGNETS:
                raise ValueError(f"gains {name}: expected {N_MAGNETS} numbers (one per magnet), "
                                 f"got {len(vals)}")
            object.__setattr__(self, name, vals)

    # -- constructors ------------------------------------------------------
    @classmethod
    def uniform(cls, gains: "Gains") -> "LoopGains":
        return cls((gains.kp,) * N_MAGNETS, (gains.kd,) * N_MAGNETS, (gains.ki,) * N_MAGNETS)

    @classmethod
    def per_frame(cls, frames) -> "LoopGains":
        """From the gains of frames 1 to 4 (four :class:`Gains` or (kp, kd[, ki]) tuples)."""
        frames = list(frames)
        if len(frames) != N_MAGNETS // 4:
            raise ValueError(f"per-frame gains: expected 4 frames, got {len(frames)}")
        gs = [f if isinstance(f, Gains) else Gains(*f) for f in frames]
        rep = lambda attr: tuple(getattr(g, attr) for g in gs for _ in range(4))  # noqa: E731
        return cls(rep("kp"), rep("kd"), rep("ki"))

    # -- views ---------------------------------------------------------------
    @property
    def has_integral(self) -> bool:
        return any(k != 0.0 for k in self.ki)

    @property
    def uniform_gains(self):
        """The one :class:`Gains` all 16 magnets share, or None."""
        if len(set(self.kp)) == len(set(self.kd)) == len(set(self.ki)) == 1:
            return Gains(self.kp[0], self.kd[0], self.ki[0])
        return None

    @property
    def frames(self):
        """The four frames' :class:`Gains` when each frame's magnets share one set, else None."""
        out = []
        for j in range(4):
            sl = slice(4 * j, 4 * j + 4)
            trip = {(a, b, c) for a, b, c in zip(self.kp[sl], self.kd[sl], self.ki[sl])}
            if len(trip) != 1:
                return None
            out.append(Gains(*trip.pop()))
        return tuple(out)

    def arrays(self):
        """(kp, kd, ki) as float arrays of shape (16,)."""
        return np.array(self.kp), np.array(self.kd), np.array(self.ki)

    def scaled_integral(self, factor: float) -> "LoopGains":
        return LoopGains(self.kp, self.kd, tuple(k * factor for k in self.ki))

    def to_dict(self) -> dict:
        """JSON form: the uniform short form, or ``frame_gains`` (4 x [kp, kd, ki]) or, per
        magnet, ``magnet_gains`` (16 x [kp, kd, ki])."""
        u = self.uniform_gains
        if u is not None:
            return {"kp": u.kp, "kd": u.kd, "ki": u.ki}
        fr = self.frames
        if fr is not None:
            return {"frame_gains": [[g.kp, g.kd, g.ki] for g in fr]}
        return {"magnet_gains": [[a, b, c] for a, b, c in zip(self.kp, self.kd, self.ki)]}

    def __str__(self):
        fr = self.frames
        if fr is not None:
            return ", ".join(f"f{j + 1} {g.kp:g}/{g.kd:g}" + (f"/{g.ki:g}" if g.ki else "")
                             for j, g in enumerate(fr))
        return "per-magnet gains"


def loop_gains(gains) -> LoopGains:
    """A :class:`LoopGains` from a :class:`Gains`, a LoopGains, or four frames' gains."""
    if isinstance(gains, LoopGains):
        return gains
    if isinstance(gains, Gains):
        return LoopGains.uniform(gains)
    if isinstance(gains, (list, tuple)):
        return LoopGains.per_frame(gains)
    raise ValueError(f"gains: expected Gains or LoopGains, got {gains!r}")


def simplify_gains(gains):
    """The short form where there is one: a :class:`Gains` for uniform gains, else the
    :class:`LoopGains`. Every computation goes through this, so uniform gains given either way
    give the same numbers bit for bit."""
    if isinstance(gains, Gains):
        return gains
    lg = loop_gains(gains)
    u = lg.uniform_gains
    return u if u is not None else lg


def gains_to_dict(gains) -> dict:
    """JSON form of either kind of gains (uniform: kp, kd, ki)."""
    g = simplify_gains(gains)
    if isinstance(g, Gains):
        return {"kp": g.kp, "kd": g.kd, "ki": g.ki}
    return g.to_dict()
