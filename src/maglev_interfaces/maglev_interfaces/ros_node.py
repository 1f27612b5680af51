"""What every node process shares: its ``main`` (:func:`run_node`), the parameter-service
thread, the companion node of the data path, declaration of a node's parameter table,
rejected-message accounting, diagnostics, and graph queries."""
from __future__ import annotations

import math
import os
import sys
import time

from maglev_core.blas import one_blas_thread
from maglev_core.errors import MaglevError
from maglev_interfaces.parameters import ParameterTable
from maglev_interfaces.qos import qos_text

_STOP = {"requested": False}
#: limits held for the life of the process (run_node: one BLAS thread)


_LIMITS = {}


def stop_requested() -> bool:
    """With ``run_node(own_signals=True)``: whether SIGINT or SIGTERM has arrived."""
    return _STOP["requested"]


def run_node(name, make_node, spin, args=None, own_signals=False, on_interrupt=None) -> int:
    """The ``main()`` of every node executable: init, build, spin, clean shutdown.

    ``make_node()`` builds the node (or a host of nodes with ``service_nodes``: their parameter
    services are served by one :class:`ServiceThread`); ``spin(node)`` runs it and may return
    the exit status. A :class:`~maglev_core.errors.MaglevError` (a configuration error naming
    its file, parameter or value) or an rclpy parameter error prints one line and returns its
    exit code (2); SIGINT/SIGTERM (also when it interrupts a publish) end the node quietly with
    0, after ``on_interrupt(node)``. ``own_signals``: rclpy installs no signal handlers; SIGINT
    and SIGTERM only set :func:`stop_requested`, which ``spin`` must poll (the context stays
    valid for the shutdown work of ``destroy_node``). ``own_signals="raise"``: rclpy installs no
    signal handlers either, and the first SIGINT or SIGTERM raises KeyboardInterrupt in the main
    thread (for a ``spin`` that does not poll), every later one ignored: a burst of them (a
    terminal's Ctrl-C, then ``ros2 launch``'s) never reaches rclpy's C++ signal thread mid-exit.
    ``destroy_node()`` runs last, always.
    """
    import signal
    import sys

    import rclpy
    from rclpy.exceptions import InvalidParameterTypeException, ParameterException
    prepare_process()
    _ROS_ARGV[:] = [list(args) if args is not None else list(sys.argv)]
    if own_signals:
        from rclpy.signals import SignalHandlerOptions
        rclpy.init(args=args, signal_handler_options=SignalHandlerOptions.NO)
        raising = own_signals == "raise"

        def _request_stop(signum, frame):
            _STOP["requested"] = True
            if raising:
                _shutting_down()           # the rest of a burst is ignored
                raise KeyboardInterrupt
        signal.signal(signal.SIGINT, _request_stop)
        signal.signal(signal.SIGTERM, _request_stop)
    else:
        rclpy.init(args=args)
    node = None
    services = None
    code = 0
    try:
        node = make_node()
        services = ServiceThread(*getattr(node, "service_nodes", [node]))
        prime_log_callers()
        result = spin(node)
        code = result if isinstance(result, int) else 0
    except MaglevError as exc:
        print(f"{name}: {exc}", file=sys.stderr)
        code = exc.exit_code
    except (InvalidParameterTypeException, ParameterException) as exc:
        print(f"{name}: parameter: {exc}", file=sys.stderr)
        code = 2
    except (KeyboardInterrupt, SystemExit):
        _shutting_down()
        if node is not None and on_interrupt is not None:
            on_interrupt(node)
    except Exception:  # noqa: BLE001 - a publish racing SIGINT/SIGTERM is a normal exit
        if rclpy.ok():
            raise
        _shutting_down()
        if node is not None and on_interrupt is not None:
            on_interrupt(node)
    finally:
        _shutting_down()
        if services is not None:
            services.stop()
        if node is not None:
            node.destroy_node()
        context = rclpy.get_default_context()
        rclpy.try_shutdown()
        # finalise the context (the DDS participant and its threads) here, not when the
        # interpreter exits and frees it in whatever order: a participant torn down during
        # finalisation aborted the process now and then ("terminate called without an active
        # exception", exit -6, under load after a SIGINT burst)
        del node, services
        import gc
        gc.collect()
        context.destroy()
    return code


def prime_log_callers():
    """Before a node's loop: what rclpy's logger does on its first call, done now.

    Every rclpy log call names its caller through ``inspect.getframeinfo``, and the first one
    in a process maps every module loaded to its file: 25-60 ms on this host. A node's first
    warning in the middle of its loop (the monitor's first failure, the plant's first magnet at
    a limit) stalled it that long, past the loop's acknowledgement window; later calls cost
    about 0.5 ms. Called again after lazy imports, it maps only the new modules."""
    import inspect
    inspect.getframeinfo(sys._getframe())


def _shutting_down():
    """The node is ending: a further SIGINT or SIGTERM (a terminal's Ctrl-C reaches the whole
    process group, then ``ros2 launch`` sends its own) must not break off the shutdown work (the
    results written, the nodes destroyed) with a traceback: ignore them from here on. SIGKILL
    still ends a shutdown that hangs (``ros2 launch`` sends it when its timeouts pass)."""
    import signal
    import threading
    if threading.current_thread() is threading.main_thread():
        for sig in (signal.SIGINT, signal.SIGTERM):
            try:
                signal.signal(sig, signal.SIG_IGN)
            except (OSError, ValueError):
                pass


class ServiceThread:
    """Spins the given nodes (parameter services, timers, graph events) with a
    SingleThreadedExecutor in a daemon thread, while the data path runs its own wait loop on a
    companion node (:func:`io_node`) that no executor spins. The executor sleeps in its wait set
    (GIL released) until a request arrives, so the 1 kHz path pays nothing for it."""

    def __init__(self, *nodes):
        import threading
        from rclpy.executors import SingleThreadedExecutor
        self.executor = SingleThreadedExecutor(context=nodes[0].context)
        for n in nodes:
            self.executor.add_node(n)
        self._context = nodes[0].context
        self._stop = threading.Event()
        self.error = None           # what ended the thread, if it was not a shutdown
        self.thread = threading.Thread(target=self._spin, daemon=True, name="ros-services")
        self.thread.start()

    #: the longest the executor waits before it looks at the stop flag again (stop() wakes it at
    #: once; each wake-up builds the wait set of every node served, ~2 ms for the 13 of a
    #: three-car train's process: at 0.1 s that was 2 % of a core)
    WAKE_S = 1.0

    def _spin(self):
        # spin_once with a timeout rather than spin(): the thread ends promptly after stop()
        # (which wakes the executor), before the nodes are destroyed, whatever state the
        # context is in
        try:
            while not self._stop.is_set() and self._context.ok():
                self.executor.spin_once(timeout_sec=self.WAKE_S)
        except Exception as exc:  # noqa: BLE001 - sorted below
            if self._stop.is_set() or not self._context.ok():
                return              # a shutdown race: the node is going anyway
            self.error = exc        # a real failure: the parameter services are gone; say so
            import traceback
            print(f"parameter services stopped: {type(exc).__name__}: {exc}", file=sys.stderr)
            traceback.print_exc()

    def stop(self):
        self._stop.set()
        try:
            self.executor.wake()
        except Exception as exc:  # noqa: BLE001 - kept for whoever asks; the wait ends within WAKE_S
            self.error = self.error or exc
        self.thread.join(timeout=5.0)
        try:
            self.executor.shutdown(timeout_sec=1.0)
        except Exception as exc:  # noqa: BLE001 - at shutdown: kept for whoever asks
            self.error = self.error or exc


class SimClock:
    """``use_sim_time`` for a node on the 1 kHz path: its ROS clock is set from the sim time its
    data path reads anyway (the gaps stamps: the plant publishes ``/clock`` with the same stamp
    each step, and a replay republishes both), instead of from rclpy's ``/clock`` subscription,
    a Python callback for every step (with every node on sim time that halved the loop's
    real-time factor, 1.0 to 0.5). The clock moves in steps of ``resolution_s`` of sim time (a
    time override wakes the node's executor for its timers; every step at 1 kHz cost the loop
    15 %), as a replay's 100 Hz ``/clock`` does: a timer on ROS time fires within that of its
    time. With ``use_sim_time`` false it does nothing."""

    #: how finely the node's ROS clock follows the sim time (s)
    RESOLUTION_S = 0.01

    def __init__(self, node, resolution_s: float = RESOLUTION_S):
        self._ts = getattr(node, "_time_source", None)
        self._node = node
        self._last = -1
        self._step = int(round(resolution_s * 1e9))
        if self._ts is None:
            return
        # the time source keeps its parameter callback (use_sim_time set at run time still
        # switches the clock), but never subscribes /clock itself
        self._ts._subscribe_to_clock_topic = lambda: None
        sub = self._ts._clock_sub
        if sub is not None:
            self._ts._clock_sub = None
            node.destroy_subscription(sub)

    @property
    def active(self) -> bool:
        return self._ts is not None and self._ts.ros_time_is_active

    @property
    def next_ns(self) -> int:
        """The first sim time (ns) that moves the clock: :meth:`advance` of an earlier one does
        nothing (a data path serving several nodes calls none of theirs before the first)."""
        return self._last + self._step

    def advance(self, ns: int):
        """The sim time reached (ns): the node's ROS clock reads it from now on."""
        if ns is None or ns < self._last + self._step or not self.active:
            return
        from rclpy.time import Time
        from rclpy.clock_type import ClockType
        self._last = ns
        t = Time(nanoseconds=int(ns), clock_type=ClockType.ROS_TIME)
        self._ts._last_time_set = t
        for clock in self._ts._associated_clocks:
            clock.set_ros_time_override(t)


#: the name suffixes of the data-path companion nodes (:func:`io_node`): a graph endpoint of
#: ``maglev_monitor_io`` belongs to the participant ``maglev_monitor``
COMPANION_SUFFIXES = ("_group_io", "_io")


def io_node(node, suffix: str = "_io"):
    """The companion node that carries a node's hot-path subscriptions.

    It is created without the global command-line arguments (a ``-r __node:=NAME`` remap would
    otherwise give it the main node's name: duplicate names in ``ros2 node list``), in the
    main node's namespace, without parameter services and rosout; nothing spins it, the node's
    own wait loop (:class:`WaitLoop`) takes its messages."""
    import rclpy
    if suffix not in COMPANION_SUFFIXES:
        raise ValueError(f"companion suffix must be one of {COMPANION_SUFFIXES}, got {suffix!r}")
    remaps = topic_remaps(_ROS_ARGV[0] if _ROS_ARGV else sys.argv, node.get_name())
    return rclpy.create_node(f"{node.get_name()}{suffix}", namespace=node.get_namespace(),
                             context=node.context, use_global_arguments=False,
                             cli_args=["--ros-args", *[a for r in remaps for a in ("-r", r)]] if remaps else None,
                             start_parameter_services=False, enable_rosout=False)


#: the command line run_node gave rclpy (None: sys.argv)
_ROS_ARGV = []


def topic_remaps(argv, node_name: str) -> list:
    """The topic remap rules of the ROS arguments in ``argv`` (``--ros-args -r FROM:=TO``, also
    ``--remap``) that apply to the node ``node_name``: every rule for all nodes and the rules
    ``node_name:FROM:=TO`` for it (as ``FROM:=TO``), but no rule of the node's name or namespace
    (``__node``, ``__name``, ``__ns``): a companion node takes the topic remaps of its node."""
    out = []
    ros = False
    it = iter(argv or [])
    for a in it:
        if a == "--ros-args":
            ros = True
        elif a == "--":
            ros = False
        elif ros and a in ("-r", "--remap"):
            rule = next(it, "")
            lhs, sep, rhs = rule.partition(":=")
            if not sep:
                continue
            target, _, name = lhs.rpartition(":") if ":" in lhs else ("", "", lhs)
            if target and target != node_name:
                continue
            if name in ("__node", "__name", "__ns"):
                continue
            out.append(f"{name}:={rhs}")
    return out


def declare_table(node, table: ParameterTable, skip=()) -> dict:
    """Declare every parameter of ``table`` on ``node`` (descriptor: description with the unit,
    the range as an rclpy range so ``ros2 param set`` refuses a value outside it, the choices in
    ``additional_constraints``, read-only) and return the values, each validated by the table
    (:class:`~maglev_interfaces.parameters.ParameterValueError` names the node and parameter).
    ``skip``: names not declared (a PD node has no ``ki``)."""
    from rcl_interfaces.msg import FloatingPointRange, IntegerRange, ParameterDescriptor, ParameterType
    types = {"double": ParameterType.PARAMETER_DOUBLE, "integer": ParameterType.PARAMETER_INTEGER,
             "string": ParameterType.PARAMETER_STRING, "bool": ParameterType.PARAMETER_BOOL,
             "string_array": ParameterType.PARAMETER_STRING_ARRAY,
             "double_array": ParameterType.PARAMETER_DOUBLE_ARRAY,
             "integer_array": ParameterType.PARAMETER_INTEGER_ARRAY}
    values = {}
    for p in table:
        if p.name in skip:
            continue
        desc = p.description + (f" ({p.unit})" if p.unit else "")
        d = ParameterDescriptor(name=p.name, description=desc, read_only=p.read_only, type=types[p.type])
        if p.choices:
            d.additional_constraints = "one of: " + ", ".join(str(c) for c in p.choices)
        if p.range is not None and p.type == "integer":
            d.integer_range = [IntegerRange(from_value=int(p.range[0]) + int(p.exclusive_low),
                                            to_value=int(p.range[1]), step=0)]
        elif p.range is not None and p.type == "double":
            d.floating_point_range = [FloatingPointRange(from_value=float(p.range[0]),
                                                         to_value=float(p.range[1]), step=0.0)]
        default = p.default
        if p.type == "string_array" and not default:
            from rclpy.parameter import Parameter
            default = Parameter.Type.STRING_ARRAY     # an empty list has no type of its own
        elif p.type == "double_array" and not default:
            from rclpy.parameter import Parameter
            default = Parameter.Type.DOUBLE_ARRAY
        value = node.declare_parameter(p.name, default, d).value
        if value is None:
            # a typed empty array is declared without a value, and rclpy then answers a get of
            # it (ros2 param get|dump) with nothing at all: give it its empty value
            from rclpy.parameter import Parameter
            node._parameters[p.name] = Parameter(p.name, default, [])
            value = []
        values[p.name] = p.check(list(value) if p.type.endswith("_array") else value,
                                 node.get_fully_qualified_name())
    known = set(table.names) | set(skip) | {"use_sim_time", "start_type_description_service"}
    ignored = sorted(set(getattr(node, "_parameter_overrides", {})) - known)
    if ignored:
        node.get_logger().warning(f"ignored parameters (not parameters of this node): {', '.join(ignored)}"
                                  " (docs/parameters.md lists each node's)")
    kinds = {p.name: p.type for p in table if p.name not in skip}
    node.add_pre_set_parameters_callback(lambda params: [coerce_parameter(q, kinds.get(q.name)) for q in params])
    return values


def coerce_parameter(param, kind):
    """``param`` in the declared ``kind`` where it holds the same number in another type: what
    ``ros2 param set`` sends for ``kp 1500`` (an integer for a double), ``kp 1.5e3`` (a string:
    YAML 1.1 reads no float without a dot and a signed exponent) or ``frame "2"``. Anything else
    is left as it came, for the type check to refuse with its own reason."""
    from rclpy.parameter import Parameter
    t = param.type_
    if kind == "double":
        if t == Parameter.Type.INTEGER:
            return Parameter(param.name, Parameter.Type.DOUBLE, float(param.value))
        if t == Parameter.Type.STRING:
            try:
                v = float(param.value.strip())
            except ValueError:
                return param
            if math.isfinite(v):
                return Parameter(param.name, Parameter.Type.DOUBLE, v)
    elif kind == "integer" and t == Parameter.Type.STRING:
        try:
            return Parameter(param.name, Parameter.Type.INTEGER, int(param.value.strip()))
        except ValueError:
            return param
    return param


def check_parameter_changes(table: ParameterTable, params):
    """An ``add_on_set_parameters_callback`` result for ``params`` against the table: refused,
    with the table's reason, when one is outside its type, range or choices."""
    from rcl_interfaces.msg import SetParametersResult
    for p in params:
        if p.name in table:
            try:
                table.check(p.name, p.value)
            except MaglevError as exc:
                return SetParametersResult(successful=False, reason=str(exc))
    return SetParametersResult(successful=True)


def default_env():
    """Keep DDS on this machine unless the user chose otherwise (and pick no domain)."""
    os.environ.setdefault("ROS_AUTOMATIC_DISCOVERY_RANGE", "LOCALHOST")


def prepare_process():
    """What every node process does first: :func:`default_env`, and one BLAS thread (the
    nodes' matrices are small; OpenBLAS's spinning idle threads would take a core from the
    loop; the variables cover a BLAS loaded later, e.g. scipy.linalg on first use)."""
    default_env()
    _LIMITS["blas"] = one_blas_thread(environ=True)


def ros_domain() -> str:
    """The domain and discovery range this process uses, for messages."""
    return (f"ROS_DOMAIN_ID={os.environ.get('ROS_DOMAIN_ID') or '0 (unset)'}, "
            f"ROS_AUTOMATIC_DISCOVERY_RANGE={os.environ.get('ROS_AUTOMATIC_DISCOVERY_RANGE') or 'SUBNET (unset)'}")


#: rclpy policies by the names the contract (and rosbag2's YAML) spells them


def unmatched(node, subscriptions=(), publishers=()) -> list:
    """Sentences about topics that lack a match: for each ``(topic, subscription)`` with no
    matched publisher, whether the graph knows publishers there and which QoS they offer
    (incompatible with ours, e.g. a BEST_EFFORT writer for a RELIABLE reader); likewise each
    ``(topic, publisher)`` with no matched subscriber. Read from the graph, so it needs no
    executor (rclpy's incompatible-QoS events fire only through one)."""
    out = []
    for topic, sub in subscriptions:
        if sub.get_publisher_count() >= 1:
            continue
        try:
            infos = node.get_publishers_info_by_topic(sub.topic_name)
        except Exception as exc:  # noqa: BLE001 - said, not read as "nobody there"
            out.append(f"{topic}: the graph query failed ({type(exc).__name__}: {exc})")
            continue
        if infos:
            offers = "; ".join(f"{i.node_name} offers {qos_text(i.qos_profile)}" for i in infos)
            out.append(f"{topic}: publishers with incompatible QoS ({offers}; "
                       f"requested {qos_text(sub.qos_profile)})")
        else:
            out.append(f"{topic}: no publisher")
    for topic, pub in publishers:
        if pub.get_subscription_count() >= 1:
            continue
        try:
            infos = node.get_subscriptions_info_by_topic(pub.topic_name)
        except Exception as exc:  # noqa: BLE001 - said, not read as "nobody there"
            out.append(f"{topic}: the graph query failed ({type(exc).__name__}: {exc})")
            continue
        if infos:
            req = "; ".join(f"{i.node_name} requests {qos_text(i.qos_profile)}" for i in infos)
            out.append(f"{topic}: subscribers with incompatible QoS ({req}; "
                       f"offered {qos_text(pub.qos_profile)})")
        else:
            out.append(f"{topic}: no subscriber")
    return out


class Rejects:
    """Counts of rejected messages per topic and reason, with rate-limited logging; and, apart,
    the messages of another run that were ignored (:meth:`ignore`,
    :mod:`maglev_interfaces.identity`)."""

    def __init__(self, logger, log_period_s: float = 2.0):
        self._logger = logger
        self._period = log_period_s
        self._last = {}
        self.counts = {}           # (topic, reason) -> rejected messages
        self.ignored = {}          # (topic, reason) -> messages of another run, ignored

    def _count(self, table, verb, period, topic, reason, detail):
        key = (topic, reason)
        table[key] = table.get(key, 0) + 1
        now = time.monotonic()
        if now - self._last.get((verb,) + key, -1e9) >= period:
            self._last[(verb,) + key] = now
            self._logger.warning(f"{verb} message on {topic}: {reason}"
                                 f"{(' (' + detail + ')') if detail else ''}; {table[key]} so far")

    def reject(self, topic: str, reason: str, detail: str = ""):
        self._count(self.counts, "rejected", self._period, topic, reason, detail)

    def ignore(self, topic: str, reason: str = "another run", detail: str = ""):
        """A message that is not this run's (another plant, a neighbour): ignored, counted."""
        self._count(self.ignored, "ignored", 10 * self._period, topic, reason, detail)

    @property
    def total(self) -> int:
        return sum(self.counts.values())

    @property
    def ignored_total(self) -> int:
        return sum(self.ignored.values())

    @staticmethod
    def _nested(table) -> dict:
        out = {}
        for (topic, reason), n in sorted(table.items()):
            out.setdefault(topic, {})[reason] = n
        return out

    def as_dict(self) -> dict:
        return self._nested(self.counts)

    def ignored_dict(self) -> dict:
        return self._nested(self.ignored)

    def diagnostic_values(self) -> dict:
        """``rejected_total``, ``ignored_total`` and a ``rejected|ignored <topic> <reason>``
        count each: what every node says of its inputs on /diagnostics."""
        out = {"rejected_total": self.total, "ignored_total": self.ignored_total}
        for verb, table in (("rejected", self.counts), ("ignored", self.ignored)):
            for (topic, reason), n in list(table.items()):
                out[f"{verb} {topic} {reason}"] = n
        return out


def diagnostic_status(name: str, hardware_id: str, level: int, message: str, values: dict):
    from diagnostic_msgs.msg import DiagnosticStatus, KeyValue
    st = DiagnosticStatus()
    st.level = level
    st.name = name
    st.hardware_id = hardware_id
    st.message = message
    st.values = [KeyValue(key=str(k), value=_fmt(v)) for k, v in values.items()]
    return st


def _fmt(v):
    if isinstance(v, float):
        return "nan" if math.isnan(v) else repr(v)
    return str(v)


def diagnostic_level(name: str) -> int:
    from diagnostic_msgs.msg import DiagnosticStatus
    return {"OK": DiagnosticStatus.OK, "WARN": DiagnosticStatus.WARN,
            "ERROR": DiagnosticStatus.ERROR, "STALE": DiagnosticStatus.STALE}[name]
