"""A recorded log as arrays: what ``maglev analyze`` works on. Plain Python.

Gaps and currents are decoded in bulk: every message of a topic that has the
layout of its first message (the normal case: the plant writes them from one
template) is read with one strided NumPy view; any other message is parsed on
its own. Sim time is the gaps' stamps (and the aero load's, the monitor status's);
topics without a sim-time stamp (the monitor's eigenvalues; the speed when it
cannot be paired with the aero load) are put on the sim-time axis through
their receive time, interpolated against the gaps' receive times.
"""
from __future__ import annotations

import json
import re
from dataclasses import dataclass, field

import numpy as np

from maglev_interfaces import cdr
from maglev_interfaces import contract
from maglev_log import mcap_log

#: status names of the nodes' /diagnostics entries
MONITOR_STATUS = "maglev stability monitor"
PLANT_STATUS = "maglev plant"


@dataclass
class LogData:
    """The signals of one run, on the sim-time axis (s).

    Attributes
    ----------
    t, gaps, gap_rates : gaps stamps (n,), gap delta (n, 16) in m, d delta/dt (n, 16) in m/s
    t_currents, currents : (m,), coil currents (m, 16) in A
    t_speed, speed_mps : vehicle speed samples
    t_aero, lift_n, moment_nm : aerodynamic lift F_Az (N) and pitching moment (N m)
    t_eig, eigenvalues : the monitor's eigenvalue track (list of complex arrays, 1/s)
    gains : frame -> the controller's declaration (kp, kd, ki, law; a log recorded before
        /maglev/loop also has control_rate_hz and delay_samples there)
    loop : the plant's declaration of the loop (control_rate_hz, delay_samples, vehicle_file,
        model), {} in a log recorded before /maglev/loop
    monitor : the monitor's /diagnostics entries, (t, level, message, values) each
    plant : the plant's last /diagnostics values
    counts : messages per topic in the log
    t_guideway, guideway_r, guideway_rate : the magnets' guideway displacement r_n (n, 16) in m
        and dr_n/dt in m/s (``/maglev/guideway``; empty when the run had no guideway)
    t_body, body_position, body_rate, body_accel : the car body's (z_c, theta_c) (n, 2), their
        rates and accelerations (``/maglev/car_body``; m, rad, m/s^2, rad/s^2, down and front down +)
    """

    path: str
    names: list
    t: np.ndarray
    gaps: np.ndarray
    gap_rates: np.ndarray
    t_currents: np.ndarray
    currents: np.ndarray
    t_speed: np.ndarray
    speed_mps: np.ndarray
    t_aero: np.ndarray
    lift_n: np.ndarray
    moment_nm: np.ndarray
    t_eig: np.ndarray
    eigenvalues: list
    gains: dict = field(default_factory=dict)
    loop: dict = field(default_factory=dict)
    monitor: list = field(default_factory=list)
    plant: dict = field(default_factory=dict)
    counts: dict = field(default_factory=dict)
    truncated: bool = False
    duplicates_dropped: int = 0
    bad_messages: int = 0          # messages that did not parse as their type (left out)
    namespace: str = ""            # the vehicle's namespace ("" = /maglev/...)
    car: int = 0                   # car i of a train (its /maglev/car{i}/... topics); 0: the lone car
    n_cars: int = 1                # cars of the train the log holds
    damaged: str | None = None     # why the reader stopped early, if it did
    t_guideway: np.ndarray = field(default_factory=lambda: np.zeros(0))
    guideway_r: np.ndarray = field(default_factory=lambda: np.zeros((0, 16)))
    guideway_rate: np.ndarray = field(default_factory=lambda: np.zeros((0, 16)))
    t_body: np.ndarray = field(default_factory=lambda: np.zeros(0))
    body_position: np.ndarray = field(default_factory=lambda: np.zeros((0, 2)))
    body_rate: np.ndarray = field(default_factory=lambda: np.zeros((0, 2)))
    body_accel: np.ndarray = field(default_factory=lambda: np.zeros((0, 2)))
    #: on the currents' stamps: the voltage each coil was given over the step that ended there and
    #: the controllers' answer it carried out (``/maglev/currents`` position, velocity; V, (m, 16);
    #: NaN in a log recorded before the currents carried them)
    coil_voltages: np.ndarray = field(default_factory=lambda: np.zeros((0, 16)))
    coil_commands: np.ndarray = field(default_factory=lambda: np.zeros((0, 16)))

    @property
    def has_guideway(self) -> bool:
        return len(self.t_guideway) > 0

    @property
    def duration_s(self) -> float:
        return float(self.t[-1] - self.t[0]) if len(self.t) > 1 else 0.0

    def speed_at(self, t_s) -> float | None:
        """Speed (m/s) at sim time ``t_s`` (the last sample at or before it)."""
        if not len(self.t_speed):
            return None
        i = int(np.searchsorted(self.t_speed, t_s, side="right")) - 1
        return float(self.speed_mps[max(i, 0)])


def _bulk_joint_state(datas, field_name, names):
    """(stamps ns (k,), values (k, n), bad) of JointState payloads, bulk-decoded.

    Messages with the layout of the contract's (the first message's length, the
    contract's names in its order, ``n`` values in the field) are read with one
    strided view; any other is parsed on its own and its values placed by name
    (NaN where a name is missing). ``bad`` counts messages that do not parse
    (their stamp is -1, their values NaN).
    """
    n = len(names)
    k = len(datas)
    stamps = np.full(k, -1, dtype=np.int64)
    vals = np.full((k, n), np.nan)
    if not k:
        return stamps, vals, 0
    first = bytes(datas[0])
    lay = cdr.joint_state_layout(first)
    L = len(first)
    fast = np.zeros(k, dtype=bool)
    if (lay is not None and lay["fields"][field_name][0] == n
            and [x.decode("utf-8", "replace") for x in lay["names"]] == list(names)):
        idx = np.flatnonzero(np.fromiter((len(d) == L for d in datas), dtype=bool, count=k))
        rows = np.frombuffer(b"".join(bytes(datas[i]) for i in idx), dtype=np.uint8).reshape(len(idx), L)
        # the names (and field counts) must be the template's for the strided read to hold
        ok = np.ones(len(idx), dtype=bool)
        for a, b in lay["name_spans"] + [(co, co + 4) for co in lay["count_offsets"].values()]:
            ok &= np.all(rows[:, a:b] == rows[0, a:b], axis=1)
        good = idx[ok]
        r = rows[ok]
        sec = r[:, 4:8].copy().view("<i4")[:, 0].astype(np.int64)
        nsec = r[:, 8:12].copy().view("<u4")[:, 0].astype(np.int64)
        stamps[good] = sec * 1_000_000_000 + nsec
        off = lay["fields"][field_name][1]
        vals[good] = r[:, off:off + 8 * n].copy().view("<f8")
        fast[good] = True
    order = {nm: i for i, nm in enumerate(names)}
    bad = 0
    for i in np.flatnonzero(~fast):       # messages of another layout: one by one
        try:
            m = cdr.parse_joint_state(datas[i])
        except cdr.CdrError:
            bad += 1
            continue
        stamps[i] = m["stamp_ns"]
        arr = m[field_name]
        for nm, x in zip(m["name"], arr):
            if nm in order:
                vals[i, order[nm]] = x
    return stamps, vals, bad


#: a vehicle's gaps topic: its namespace, and the car of a train (``/maglev/car{i}/gaps``)
_GAPS_TOPIC = re.compile(r"^(.*)/maglev/(?:car(\d+)/)?gaps$")


def _vehicles(topics) -> dict:
    """namespace ('' for none) -> the cars of the train there ([] for the lone car's
    ``/maglev/gaps``), of every vehicle that has a gaps topic."""
    out = {}
    for t in topics:
        m = _GAPS_TOPIC.match(t)
        if m:
            cars = out.setdefault(m.group(1), [])
            if m.group(2):
                cars.append(int(m.group(2)))
    return {ns: sorted(c) for ns, c in out.items()}


def _namespaces(topics) -> list:
    """The namespaces ('' for none) that hold a vehicle's gaps topic."""
    return sorted(_vehicles(topics))


def load_log(path, progress=None, namespace=None, car=None) -> LogData:
    """Read a log (``.mcap`` file or bag directory) into :class:`LogData`.

    ``namespace``: which vehicle, when the log holds several (``/veh1/maglev/...``);
    by default the only one there is. ``car``: which car of a train's log (its
    ``/maglev/car{i}/...`` topics; the train's speed, loop and diagnostics with them); a train's
    log needs one (:func:`load_logs` reads every car). ``progress(done_bytes, total_bytes)`` is
    called while reading.
    """
    data = load_logs(path, progress, namespace, cars=None if car is None else [car])
    if car is None and data[0].car:
        raise mcap_log.LogError(f"{data[0].path}: the log holds a train of {data[0].n_cars} cars "
                                f"({data[0].namespace}/maglev/car1/... to car{data[0].n_cars}); choose one with --car")
    return data[0]


def load_logs(path, progress=None, namespace=None, cars=None) -> list:
    """Every car of the log's vehicle (``cars``: those; a lone car's log: [its data]), read once:
    a list of :class:`LogData`, car 1 first. See :func:`load_log`."""
    reader = mcap_log.LogReader(path)
    ns = None if namespace is None else ("/" + namespace.strip("/") if namespace.strip("/") else "")
    want = [contract.GAPS, contract.CURRENTS, contract.SPEED, contract.AERO, contract.MONITOR_EIGENVALUES,
            contract.DIAGNOSTICS, contract.GUIDEWAY, contract.CAR_BODY, contract.LOOP] + [contract.gains_topic(j) for j in range(1, contract.N_FRAMES + 1)]

    def needed(ch):   # the voltages and /clock are counted, not decoded
        generic = re.sub(r"/maglev/car\d+/", "/maglev/", ch.topic)
        return any(generic == w or generic.endswith(w) for w in want)

    raw = {}                  # topic -> (log times, payloads, type)
    for ch, log_t, _, data in reader.messages(needed, progress=progress):
        lst = raw.get(ch.topic)
        if lst is None:
            lst = raw[ch.topic] = ([], [], ch.type)
        lst[0].append(log_t)
        lst[1].append(bytes(data))     # a copy: the decompressed chunk can go
    counts = dict(reader.counts)
    vehicles = _vehicles(raw)
    found = sorted(vehicles)
    if ns is None:
        if len(found) > 1:
            raise mcap_log.LogError(
                f"{reader.path}: the log holds {len(found)} vehicles (namespaces "
                f"{', '.join(repr(x or '/') for x in found)}); choose one with --namespace")
        ns = found[0] if found else ""
    elif ns not in found:
        raise mcap_log.LogError(f"{reader.path}: no {ns}{contract.GAPS} in the log "
                                f"(vehicles: {', '.join(repr(x or '/') for x in found) or 'none'})")
    train = vehicles.get(ns, [])
    if train:
        if cars is None:
            cars = train
        missing = [c for c in cars if c not in train]
        if missing:
            raise mcap_log.LogError(f"{reader.path}: the log holds a train of cars {', '.join(map(str, train))}; "
                                    f"no car {missing[0]} (its {ns}/maglev/car{missing[0]}/gaps)")
    elif cars not in (None, [0]):
        raise mcap_log.LogError(f"{reader.path}: the log holds one car ({ns}{contract.GAPS}), not a train: "
                                f"no car {cars[0]}")
    return [_vehicle_data(reader, raw, counts, ns, c, len(train) or 1) for c in (cars if train else [0])]


def _vehicle_data(reader, raw, counts, ns, car, n_cars) -> LogData:
    """One vehicle (car ``car`` of a train, 0: the lone car) of the messages read."""
    names = contract.magnet_names()

    def topic(name, type_name):
        """The vehicle's topic (``/diagnostics`` and ``/clock`` stay global; a train's speed and
        loop are the train's, the rest the car's)."""
        full = name if name == contract.DIAGNOSTICS else ns + contract.car_topic(name, car)
        v = raw.get(full)
        if v is not None and v[2] == type_name:
            return v
        return ([], [], type_name)

    gl, gd, _ = topic(contract.GAPS, "sensor_msgs/msg/JointState")
    if not gd:
        raise mcap_log.LogError(f"{reader.path}: no {contract.GAPS} messages in the log "
                                f"(topics: {', '.join(sorted(raw)) or 'none'})")
    st, gaps, bad = _bulk_joint_state(gd, "position", names)
    _, rates, _ = _bulk_joint_state(gd, "velocity", names)
    if bad:       # unparseable samples have no stamp: leave them out
        ok = st >= 0
        st, gaps, rates, gl = st[ok], gaps[ok], rates[ok], [x for x, o in zip(gl, ok) if o]
    if not len(st):
        raise mcap_log.LogError(f"{reader.path}: none of the {len(gd)} {contract.GAPS} messages parses as "
                                f"a sensor_msgs/JointState of the contract's 16 gaps ({bad} malformed)")
    # the plant re-publishes a stalled step with the same stamp: keep the first of each
    order = np.argsort(st, kind="stable")
    st_sorted = st[order]
    keep = order[np.concatenate([[True], np.diff(st_sorted) > 0])]
    keep.sort()
    dup = len(st) - len(keep)
    t = st[keep] * 1e-9
    g_log = np.asarray(gl, dtype=np.int64)[keep]
    gaps, rates = gaps[keep], rates[keep]

    def sim_time(log_times):
        lt = np.asarray(log_times, dtype=np.int64)
        if not len(lt):
            return np.zeros(0)
        if len(g_log) < 2:
            return np.full(len(lt), t[0] if len(t) else 0.0)
        return np.interp(lt.astype(float), g_log.astype(float), t)

    cl, cd, _ = topic(contract.CURRENTS, "sensor_msgs/msg/JointState")
    cs, cur, bad_c = _bulk_joint_state(cd, "effort", names)
    # the coils' voltages of the step that ended at each stamp, and the answers they carried out
    # (NaN in a log recorded before the currents carried them)
    _, coil_v, _ = _bulk_joint_state(cd, "position", names)
    _, coil_c, _ = _bulk_joint_state(cd, "velocity", names)
    bad += bad_c
    keep_c = cs >= 0
    cs, cur, coil_v, coil_c = cs[keep_c], cur[keep_c], coil_v[keep_c], coil_c[keep_c]
    if len(cs):
        o = np.argsort(cs, kind="stable")
        u = o[np.concatenate([[True], np.diff(cs[o]) > 0])]
        cs, cur, coil_v, coil_c = cs[u], cur[u], coil_v[u], coil_c[u]
    bad_count = [bad]

    def stamped_joint_state(name, fields, jnames):
        """(t (k,), [values (k, n) per field]) of a JointState topic, sorted, one per stamp."""
        _, dat, _ = topic(name, "sensor_msgs/msg/JointState")
        if not dat:
            return np.zeros(0), [np.zeros((0, len(jnames))) for _ in fields]
        out = []
        for fld in fields:
            st_, v_, b_ = _bulk_joint_state(dat, fld, jnames)
            out.append(v_)
        bad_count[0] += b_
        ok = st_ >= 0
        st_ = st_[ok]
        out = [v_[ok] for v_ in out]
        o = np.argsort(st_, kind="stable")
        u = o[np.concatenate([[True], np.diff(st_[o]) > 0])] if len(o) else o
        return st_[u] * 1e-9, [v_[u] for v_ in out]

    t_gw, (gw_r, gw_rate) = stamped_joint_state(contract.GUIDEWAY, ("position", "velocity"), names)
    t_body, (b_pos, b_rate, b_acc) = stamped_joint_state(contract.CAR_BODY, ("position", "velocity", "effort"),
                                                         list(contract.CAR_BODY_NAMES))

    def parsed(log_times, datas, parse):
        """(log times, values) of the messages that parse; the others are counted."""
        lt, out = [], []
        for t_, d in zip(log_times, datas):
            try:
                out.append(parse(d))
                lt.append(t_)
            except (cdr.CdrError, ValueError):
                bad_count[0] += 1
        return lt, out

    # the speed: stamped (geometry_msgs/TwistStamped, twist.linear.x) since run identities; a
    # log from before has std_msgs/Float64, published just before the load of the same stamp
    sl, sd, _ = topic(contract.SPEED, "geometry_msgs/msg/TwistStamped")
    if sd:
        sl, tw = parsed(sl, sd, cdr.parse_twist_stamped)
        speed = np.array([w["linear"][0] for w in tw], dtype=float)
        t_speed_stamped = np.array([w["stamp_ns"] for w in tw], dtype=float) * 1e-9
    else:
        sl, sd, _ = topic(contract.SPEED, "std_msgs/msg/Float64")
        sl, speed = parsed(sl, sd, cdr.parse_float64)
        speed = np.array(speed, dtype=float)
        t_speed_stamped = None
    al, ad, _ = topic(contract.AERO, "geometry_msgs/msg/WrenchStamped")
    al, wr = parsed(al, ad, cdr.parse_wrench_stamped)
    el, ed, _ = topic(contract.MONITOR_EIGENVALUES, "std_msgs/msg/Float64MultiArray")
    el, arrays = parsed(el, ed, lambda d: cdr.parse_float64_multiarray(d)["data"])
    eig = [a[0::2] + 1j * a[1::2] for a in arrays]
    gains = {}
    for j in range(1, contract.N_FRAMES + 1):
        _, gdat, _ = topic(contract.gains_topic(j), "std_msgs/msg/String")
        if gdat:
            try:
                gains[j] = json.loads(cdr.parse_string(gdat[-1]))
            except ValueError:           # CdrError is one too
                bad_count[0] += 1
    loop = {}
    _, ldat, _ = topic(contract.LOOP, "std_msgs/msg/String")
    if ldat:
        try:
            loop = json.loads(cdr.parse_string(ldat[-1]))
        except ValueError:               # CdrError is one too
            bad_count[0] += 1
    monitor, plant = [], {}
    dl, dd, _ = topic(contract.DIAGNOSTICS, "diagnostic_msgs/msg/DiagnosticArray")
    dts = sim_time(dl)
    for tt, d in zip(dts, dd):
        try:
            arr = cdr.parse_diagnostic_array(d)
        except cdr.CdrError:
            bad_count[0] += 1
            continue
        for s in arr["status"]:
            if s["name"] == MONITOR_STATUS:
                # the monitor stamps its status with its sim time
                monitor.append((arr["stamp_ns"] * 1e-9, s["level"], s["message"], s["values"]))
            elif s["name"] == PLANT_STATUS:
                plant = s["values"]
    # aero stamps its load with the sim time it is for, and publishes the speed with it
    t_aero = np.array([w["stamp_ns"] for w in wr], dtype=float) * 1e-9
    if t_speed_stamped is not None:
        t_speed = t_speed_stamped
    else:
        t_speed = t_aero if len(speed) == len(wr) else sim_time(sl)
    o = np.argsort(t_speed, kind="stable")          # speed_at() searches it
    t_speed, speed = t_speed[o], speed[o]
    return LogData(path=str(reader.path), names=names, t=t, gaps=gaps, gap_rates=rates,
                   t_currents=cs * 1e-9, currents=cur, t_speed=t_speed, speed_mps=speed,
                   t_aero=t_aero, lift_n=np.array([w["force"][2] for w in wr]),
                   moment_nm=np.array([w["torque"][1] for w in wr]), t_eig=sim_time(el),
                   eigenvalues=eig, gains=gains, loop=loop, monitor=monitor, plant=plant, counts=counts,
                   truncated=reader.truncated, duplicates_dropped=int(dup), bad_messages=bad_count[0],
                   namespace=ns, car=car, n_cars=n_cars, damaged=reader.damaged, t_guideway=t_gw, guideway_r=gw_r,
                   guideway_rate=gw_rate, t_body=t_body, body_position=b_pos, body_rate=b_rate,
                   body_accel=b_acc, coil_voltages=coil_v, coil_commands=coil_c)
