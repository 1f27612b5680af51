"""The vehicle's speed against sim time: constant, a ramp, or a table (km/h in, m/s out).

What the aero node publishes (the load of Eq. 4 follows the speed), what a scenario's
``speed`` section describes, and what the runner predicts along. :func:`speed_profile`
builds one from its parameters and says what is wrong with them.
"""
from __future__ import annotations

from dataclasses import dataclass

from maglev_core.errors import ScenarioError

#: the kinds of speed profile
SPEED_PROFILES = ("constant", "ramp", "table")


@dataclass(frozen=True)
class SpeedProfile:
    """Vehicle speed versus sim time (km/h in, m/s out)."""

    profile: str
    kmh: float = 0.0
    from_kmh: float = 0.0
    to_kmh: float = 0.0
    rate_kmh_per_s: float = 0.0
    start_s: float = 0.0
    points: tuple = ()           # ((t_s, kmh), ...) for 'table'

    def speed_kmh(self, t: float) -> float:
        if self.profile == "constant":
            return self.kmh
        if self.profile == "ramp":
            if t <= self.start_s:
                return self.from_kmh
            dv = self.rate_kmh_per_s * (t - self.start_s)
            if self.to_kmh >= self.from_kmh:
                return min(self.from_kmh + dv, self.to_kmh)
            return max(self.from_kmh - dv, self.to_kmh)
        ts = [p[0] for p in self.points]
        vs = [p[1] for p in self.points]
        if t <= ts[0]:
            return vs[0]
        if t >= ts[-1]:
            return vs[-1]
        for i in range(1, len(ts)):
            if t <= ts[i]:
                f = (t - ts[i - 1]) / (ts[i] - ts[i - 1])
                return vs[i - 1] + f * (vs[i] - vs[i - 1])
        return vs[-1]

    def speed_mps(self, t: float) -> float:
        return self.speed_kmh(t) / 3.6

    def time_at_kmh(self, kmh: float):
        """First sim time at which the profile reaches ``kmh`` (None if never)."""
        if self.profile == "constant":
            return 0.0 if self.kmh >= kmh else None
        if self.profile == "ramp":
            lo, hi = sorted((self.from_kmh, self.to_kmh))
            if not lo <= kmh <= hi:
                return None
            if self.rate_kmh_per_s == 0:
                return None
            return self.start_s + abs(kmh - self.from_kmh) / self.rate_kmh_per_s
        for (t0, v0), (t1, v1) in zip(self.points, self.points[1:]):
            if (v0 - kmh) * (v1 - kmh) <= 0 and v0 != v1:
                return t0 + (kmh - v0) / (v1 - v0) * (t1 - t0)
        return None

    def to_dict(self):
        d = {"profile": self.profile}
        if self.profile == "constant":
            d["kmh"] = self.kmh
        elif self.profile == "ramp":
            d.update(from_kmh=self.from_kmh, to_kmh=self.to_kmh,
                     rate_kmh_per_s=self.rate_kmh_per_s, start_s=self.start_s)
        else:
            d["points"] = [list(p) for p in self.points]
        return d


def speed_profile(profile: str, kmh: float = 0.0, from_kmh: float = 0.0, to_kmh: float = 0.0,
                  rate_kmh_per_s: float = 1.0, start_s: float = 0.0, points=(), where: str = "speed"):
    """A :class:`SpeedProfile` from its parameters (numbers already checked for type and range);
    :class:`~maglev_core.errors.ScenarioError` names a table whose points do not make a profile
    (``where``: how the caller names the section, e.g. ``"file.yaml: speed"``)."""
    if profile not in SPEED_PROFILES:
        raise ScenarioError(f"{where}.profile: expected one of {', '.join(SPEED_PROFILES)}, got {profile!r}")
    if profile == "constant":
        return SpeedProfile("constant", kmh=float(kmh))
    if profile == "ramp":
        return SpeedProfile("ramp", from_kmh=float(from_kmh), to_kmh=float(to_kmh),
                            rate_kmh_per_s=float(rate_kmh_per_s), start_s=float(start_s))
    pts = list(points)
    if len(pts) < 2:
        raise ScenarioError(f"{where}.points: expected a list of at least two [t_s, kmh] pairs")
    clean = []
    for i, pt in enumerate(pts):
        if (not isinstance(pt, (list, tuple)) or len(pt) != 2
                or any(isinstance(x, bool) or not isinstance(x, (int, float)) for x in pt)):
            raise ScenarioError(f"{where}.points[{i}]: expected [t_s, kmh], got {pt!r}")
        if pt[1] < 0:
            raise ScenarioError(f"{where}.points[{i}]: speed must be non-negative, got {pt[1]!r}")
        if clean and pt[0] <= clean[-1][0]:
            raise ScenarioError(f"{where}.points[{i}]: times must increase")
        clean.append((float(pt[0]), float(pt[1])))
    return SpeedProfile("table", points=tuple(clean))
