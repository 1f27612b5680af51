"""Unsteady aerodynamic events: increments of a car's lift and moment coefficients in time.

An event adds dC_L(t) and dC_theta(t) to the car's steady coefficients; at speed v its load on
the car body is (Eq. 4 with the increments)

    dF(t) = 1/2 rho A_v v^2 dC_L(t)          (N, upward positive: unloads the magnets)
    dM(t) = 1/2 rho A_v L v^2 dC_theta(t)    (N m, positive loads the front magnets, Eq. 13)

Shapes (``t0`` the start, ``tau`` the duration, ``A`` the amplitude of each coefficient):

``one_minus_cos``
    dC(t) = A/2 (1 - cos(2 pi (t - t0)/tau)) for t0 <= t <= t0 + tau, 0 outside (a gust, the
    pressure pulse of a passing train).
``step_ramp``
    0 before t0, rising linearly to A at t0 + tau and staying there (a tunnel entry).
``table``
    rows (t, dC_L, dC_theta), linear between rows, 0 before the first row and the last row's
    values after it.

The presets (:data:`PRESETS`) are engineering choices, not the paper's numbers; docs/events.md
says why each is what it is. No event is ever evaluated from text: a table is numbers only.
"""
from __future__ import annotations

import math
from dataclasses import dataclass, field, replace

import numpy as np

from maglev_core.errors import EventError

SHAPES = ("one_minus_cos", "step_ramp", "table")
#: where an event starts when nothing says (s): the response shows the steady state first
DEFAULT_START_S = 0.1


@dataclass(frozen=True)
class AeroEvent:
    """One unsteady load event on one car (see the module docstring).

    Attributes
    ----------
    shape : one of :data:`SHAPES`
    dcl, dcth : amplitudes of dC_L and dC_theta (1); unused by a table
    tau : duration (s); unused by a table
    t0 : start (s)
    rows : a table's (t, dC_L, dC_theta) rows, t increasing
    known : the controllers feed it forward too (otherwise it is a disturbance to reject)
    car : the car it acts on (1 = the front car; the lone car is car 1)
    name : a preset's name, or the shape
    """

    shape: str
    dcl: float = 0.0
    dcth: float = 0.0
    tau: float = 0.0
    t0: float = DEFAULT_START_S
    rows: tuple = field(default=())
    known: bool = False
    car: int = 1
    name: str = ""

    def __post_init__(self):
        if self.shape not in SHAPES:
            raise EventError(f"event shape {self.shape!r}: choose one of {', '.join(SHAPES)}")
        for key in ("dcl", "dcth", "tau", "t0"):
            v = getattr(self, key)
            if isinstance(v, bool) or not isinstance(v, (int, float)) or not math.isfinite(v):
                raise EventError(f"event {key}: expected a finite number, got {v!r}")
        if self.t0 < 0:
            raise EventError(f"event t0: must be >= 0 s, got {self.t0}")
        if self.shape != "table" and self.tau <= 0:
            raise EventError(f"event tau: a {self.shape} needs a positive duration (s), got {self.tau}")
        if self.shape == "table":
            rows = np.asarray(self.rows, dtype=float) if len(self.rows) else np.zeros((0, 3))
            if rows.ndim != 2 or rows.shape[1] != 3 or len(rows) < 1:
                raise EventError("event table: expected rows of (t, dC_L, dC_theta), at least one")
            if not np.all(np.isfinite(rows)):
                raise EventError("event table: every value must be finite")
            if np.any(np.diff(rows[:, 0]) <= 0):
                raise EventError("event table: the times must increase from row to row")
            if rows[0, 0] < 0:
                raise EventError(f"event table: times start at >= 0 s, got {rows[0, 0]}")
        if isinstance(self.car, bool) or not isinstance(self.car, int) or self.car < 1:
            raise EventError(f"event car: expected a car number >= 1, got {self.car!r}")

    @property
    def end_s(self) -> float:
        """When the event's coefficients stop changing (s)."""
        if self.shape == "table":
            return float(self.rows[-1][0])
        return self.t0 + self.tau

    def coefficients(self, t) -> tuple:
        """(dC_L(t), dC_theta(t)) at the times ``t`` (s, scalar or array)."""
        t = np.asarray(t, dtype=float)
        if self.shape == "table":
            r = np.asarray(self.rows, dtype=float)
            before = t < r[0, 0]
            cl = np.where(before, 0.0, np.interp(t, r[:, 0], r[:, 1]))
            cth = np.where(before, 0.0, np.interp(t, r[:, 0], r[:, 2]))
            return cl, cth
        u = (t - self.t0) / self.tau
        if self.shape == "one_minus_cos":
            w = np.where((u >= 0) & (u <= 1), 0.5 * (1.0 - np.cos(2.0 * np.pi * np.clip(u, 0, 1))), 0.0)
        else:                                             # step_ramp
            w = np.clip(u, 0.0, 1.0)
        return self.dcl * w, self.dcth * w

    def scaled(self, factor: float) -> "AeroEvent":
        """The same event with its amplitudes times ``factor``."""
        if self.shape == "table":
            r = np.asarray(self.rows, dtype=float).copy()
            r[:, 1:] *= factor
            return replace(self, rows=tuple(map(tuple, r)))
        return replace(self, dcl=self.dcl * factor, dcth=self.dcth * factor)

    def to_dict(self) -> dict:
        d = {"shape": self.shape, "t0_s": self.t0, "known": self.known, "car": self.car,
             "name": self.name or self.shape}
        if self.shape == "table":
            d["rows"] = [list(map(float, r)) for r in self.rows]
        else:
            d.update(dcl=self.dcl, dcth=self.dcth, tau_s=self.tau)
        return d


#: Named events (amplitudes of dC_L, dC_theta; duration tau, s). Engineering choices, written
#: in docs/events.md: a passing train's bow pulse (a 25 m nose past at a 220 m/s closing speed
#: is about 0.1 s; its lift and nose-down moment increments ~1/3 of the front car's steady
#: ones), a crosswind gust (a 1 s one-minus-cosine), a tunnel entry (a 0.3 s ramp to a
#: sustained lift and moment increment).
PRESETS = {
    "passing_train": dict(shape="one_minus_cos", dcl=0.2, dcth=0.3, tau=0.1),
    "gust": dict(shape="one_minus_cos", dcl=0.15, dcth=0.1, tau=1.0),
    "tunnel_entry": dict(shape="step_ramp", dcl=0.1, dcth=0.2, tau=0.3),
}


def preset(name: str, **overrides) -> AeroEvent:
    """A named event (:data:`PRESETS`), fields overridable (``t0``, ``known``, ``car``...)."""
    if name not in PRESETS:
        raise EventError(f"unknown event preset {name!r}; choose one of {', '.join(PRESETS)}")
    return AeroEvent(**{**PRESETS[name], "name": name, **overrides})


def parse_event(text: str, t0: float = DEFAULT_START_S, known: bool = False, car: int = 1) -> AeroEvent:
    """An event from the command line: ``SHAPE:DCL:DCTH:TAU[:T0]`` or a preset's name (its
    ``[:T0]`` too), e.g. ``one_minus_cos:0.2:0.3:0.1`` or ``passing_train:0.5``."""
    if not isinstance(text, str) or not text.strip():
        raise EventError("--event: expected SHAPE:DCL:DCTH:TAU[:T0] or a preset name "
                         f"({', '.join(PRESETS)})")
    parts = text.strip().split(":")
    head = parts[0]

    def num(s, what):
        try:
            v = float(s)
        except ValueError:
            raise EventError(f"--event {text!r}: {what} {s!r} is not a number") from None
        if not math.isfinite(v):
            raise EventError(f"--event {text!r}: {what} must be finite, got {s!r}")
        return v

    if head in PRESETS:
        if len(parts) > 2:
            raise EventError(f"--event {text!r}: a preset takes at most its start, PRESET[:T0]")
        start = num(parts[1], "T0") if len(parts) == 2 else t0
        return preset(head, t0=start, known=known, car=car)
    if head == "table":
        raise EventError(f"--event {text!r}: a table event comes from a scenario file or the core "
                         "(AeroEvent(shape='table', rows=...)), not from one argument")
    if head not in SHAPES:
        raise EventError(f"--event {text!r}: unknown shape {head!r}; choose one of "
                         f"{', '.join(s for s in SHAPES if s != 'table')} or a preset "
                         f"({', '.join(PRESETS)})")
    if len(parts) not in (4, 5):
        raise EventError(f"--event {text!r}: expected SHAPE:DCL:DCTH:TAU[:T0]")
    dcl, dcth, tau = (num(parts[1], "DCL"), num(parts[2], "DCTH"), num(parts[3], "TAU"))
    start = num(parts[4], "T0") if len(parts) == 5 else t0
    return AeroEvent(shape=head, dcl=dcl, dcth=dcth, tau=tau, t0=start, known=known, car=car)


def event_from_dict(d, where: str = "event") -> AeroEvent:
    """An event from a scenario's mapping: ``{preset: NAME}`` or ``{shape, dcl, dcth, tau}``, with
    optional ``t0``, ``known``, ``car``; a table ``{shape: table, rows: [[t, dcl, dcth], ...]}``."""
    if not isinstance(d, dict):
        raise EventError(f"{where}: expected a mapping, got {type(d).__name__}")
    known_keys = {"preset", "shape", "dcl", "dcth", "tau", "t0", "known", "car", "rows"}
    unknown = sorted(set(d) - known_keys)
    if unknown:
        raise EventError(f"{where}: unknown key(s) {', '.join(unknown)} (known: {', '.join(sorted(known_keys))})")
    if "known" in d and not isinstance(d["known"], bool):
        raise EventError(f"{where}.known: expected true or false, got {d['known']!r}")
    try:
        if "preset" in d:
            extra = {k: d[k] for k in ("t0", "known", "car") if k in d}
            return preset(d["preset"], **extra)
        kw = {k: d[k] for k in ("shape", "dcl", "dcth", "tau", "t0", "known", "car") if k in d}
        if "rows" in d:
            rows = d["rows"]
            if not isinstance(rows, list) or not all(isinstance(r, list) and len(r) == 3 for r in rows):
                raise EventError("rows: expected a list of [t, dC_L, dC_theta]")
            for r in rows:
                for x in r:
                    if isinstance(x, bool) or not isinstance(x, (int, float)):
                        raise EventError(f"rows: expected numbers, got {x!r}")
            kw["rows"] = tuple(tuple(float(x) for x in r) for r in rows)
        if "shape" not in kw:
            raise EventError("missing key 'shape' (or 'preset')")
        return AeroEvent(**kw)
    except (EventError, TypeError) as exc:
        raise EventError(f"{where}: {exc}") from None


def event_coefficients(events, t, car: int = 1) -> tuple:
    """The summed (dC_L(t), dC_theta(t)) of the ``events`` acting on ``car``."""
    t = np.asarray(t, dtype=float)
    cl = np.zeros_like(t)
    cth = np.zeros_like(t)
    for e in events:
        if e.car == car:
            a, b = e.coefficients(t)
            cl = cl + a
            cth = cth + b
    return cl, cth


def events_from_json(text: str, n_cars: int = 1, where: str = "parameter events_json") -> list:
    """The events of a JSON list of event mappings (:func:`event_from_dict`), "" for none; each
    on a car 1..``n_cars``. Only numbers, strings and booleans are read: nothing is executed."""
    import json
    if not text or not text.strip():
        return []
    try:
        data = json.loads(text)
    except ValueError as exc:
        raise EventError(f"{where}: not valid JSON ({exc})") from None
    if not isinstance(data, list):
        raise EventError(f"{where}: expected a JSON list of events, got {type(data).__name__}")
    out = [event_from_dict(d, f"{where}[{i}]") for i, d in enumerate(data)]
    for i, e in enumerate(out):
        if e.car > n_cars:
            raise EventError(f"{where}[{i}].car: {e.car}, but the run has {n_cars} car(s)")
        if e.known and n_cars > 1:
            raise EventError(f"{where}[{i}].known: true: a known event's feedforward models one car "
                             "body on its suspension; a train's coupled car bodies are not (leave it "
                             "a disturbance, known: false)")
    return out


def events_to_json(events) -> str:
    """The JSON the aero node takes (``events_json``) for ``events``."""
    import json
    out = []
    for e in events:
        d = {"shape": e.shape, "t0": e.t0, "car": e.car, "known": e.known}
        if e.shape == "table":
            d["rows"] = [list(map(float, r)) for r in e.rows]
        else:
            d.update(dcl=e.dcl, dcth=e.dcth, tau=e.tau)
        out.append(d)
    return json.dumps(out)
