"""Parameter tables: one per node, from which everything about a node's parameters comes.

Each node has one :class:`ParameterTable` in plain Python beside it (``maglev_sim/plant_params.py``
and so on): name, type, default, range or choices, unit, description, read-only. From it

* the node declares its parameters with descriptors (:func:`maglev_interfaces.node.declare_table`),
  and validates changes at run time (:meth:`ParameterTable.check`);
* the scenario validates what it hands the node (``maglev_bringup.scenario``), with the same
  ranges and the same messages;
* the shipped params YAML files and the parameter tables of ``docs/parameters.md`` are generated
  (``python -m maglev_bringup.param_docs --write``; a test fails on a stale copy).

A run-wide fact that several nodes need (the control rate, the computation delay, the vehicle
file) has one owner, the plant (``owner=True``): the plant declares it on the latched topic
``/maglev/loop`` (:mod:`maglev_interfaces.lockstep`) and the other nodes learn it from there; no
other table holds it. This is what ``generate_parameter_library`` does for C++ ROS 2 packages,
done the same way in Python. No ROS import here.
"""
from __future__ import annotations

import math
from dataclasses import dataclass

from maglev_core.errors import MaglevError

#: parameter types as ROS names them (rcl_interfaces/ParameterType)
TYPES = ("double", "integer", "string", "bool", "string_array", "double_array", "integer_array")


class ParameterValueError(MaglevError, ValueError):
    """A parameter value outside its table's type, range or choices (the message names the node,
    the parameter, what is allowed and the value)."""


@dataclass(frozen=True)
class Param:
    """One parameter of a node.

    Parameters
    ----------
    name : the ROS parameter name
    type : one of :data:`TYPES`
    default : the default value (the one place it is written)
    description : one sentence, without the unit
    unit : SI unit ("" for none)
    range : (low, high), inclusive, for numbers; None: any finite number
    choices : the allowed values of a string
    read_only : True when a change at run time makes no sense
    owner : a run-wide fact this node owns and declares on ``/maglev/loop``
    exclusive_low, exclusive_high : the ends of ``range`` that are excluded (a rate > 0)
    """

    name: str
    type: str
    default: object
    description: str
    unit: str = ""
    range: tuple | None = None
    choices: tuple | None = None
    read_only: bool = True
    owner: bool = False
    exclusive_low: bool = False
    exclusive_high: bool = False

    def __post_init__(self):
        if self.type not in TYPES:
            raise ValueError(f"parameter {self.name}: type {self.type!r} is not one of {TYPES}")
        self.check(self.default, "default")

    @property
    def allowed(self) -> str:
        """What the parameter accepts, in words (for messages and the docs)."""
        if self.choices:
            return " | ".join(str(c) for c in self.choices)
        if self.range is not None:
            lo, hi = self.range
            left = "(" if self.exclusive_low else "["
            right = ")" if self.exclusive_high else "]"
            return f"{left}{_fmt(lo)}, {_fmt(hi)}{right}"
        return {"double": "finite number", "integer": "integer", "string": "text", "bool": "true | false",
                "string_array": "list of text", "double_array": "list of numbers",
                "integer_array": "list of whole numbers"}[self.type]

    def check(self, value, where: str = ""):
        """``value`` as the parameter's type, or :class:`ParameterValueError` naming it."""
        v, why = self.problem(value)
        if why:
            raise ParameterValueError(f"{where + ': ' if where else ''}parameter {self.name}: {why}")
        return v

    def problem(self, value):
        """``(value as the parameter's type, None)``, or ``(None, "expected ..., got ...")``."""
        def bad(why):
            return None, f"expected {why}, got {value!r}"
        t = self.type
        if t == "double":
            if isinstance(value, bool) or not isinstance(value, (int, float)):
                return bad("a number")
            v = float(value)
            if not math.isfinite(v):
                return bad("a finite number")
        elif t == "integer":
            if isinstance(value, bool) or not (isinstance(value, int) or
                                               (isinstance(value, float) and value.is_integer())):
                return bad("a whole number")
            v = int(value)
        elif t == "bool":
            if not isinstance(value, bool):
                return bad("true or false")
            v = value
        elif t == "string":
            if not isinstance(value, str):
                return bad("text")
            v = value
        elif t == "string_array":
            if isinstance(value, str) or not all(isinstance(x, str) for x in value):
                return bad("a list of text")
            v = [str(x) for x in value]
        elif t == "integer_array":
            if isinstance(value, str) or not all(
                    not isinstance(x, bool) and (isinstance(x, int) or (isinstance(x, float) and x.is_integer()))
                    for x in value):
                return bad("a list of whole numbers")
            v = [int(x) for x in value]
        else:
            try:
                v = [float(x) for x in value]
            except (TypeError, ValueError):
                return bad("a list of numbers")
            if isinstance(value, str) or not all(math.isfinite(x) for x in v):
                return bad("a list of finite numbers")
        if self.choices and v not in self.choices:
            return bad(self.allowed)
        if self.range is not None and t in ("double", "integer"):
            lo, hi = self.range
            if not ((v > lo if self.exclusive_low else v >= lo) and (v < hi if self.exclusive_high else v <= hi)):
                return bad(f"a value in {self.allowed}{(' ' + self.unit) if self.unit else ''}")
        return v, None


def _fmt(x) -> str:
    if isinstance(x, float) and x.is_integer() and abs(x) < 1e16:
        return str(int(x)) if abs(x) >= 1000 else repr(x)
    return repr(x)


class ParameterTable:
    """The parameters of one node (or of a family of nodes, e.g. the frame controllers).

    Parameters
    ----------
    node : the node's name as ``maglev run`` starts it (``{law}``/``{j}`` where it varies)
    params : the :class:`Param` rows, in declaration order
    summary : one sentence on the node, for the docs
    """

    def __init__(self, node: str, params, summary: str = ""):
        self.node = node
        self.summary = summary
        self.params = tuple(params)
        self._by_name = {p.name: p for p in self.params}
        if len(self._by_name) != len(self.params):
            raise ValueError(f"{node}: a parameter is listed twice")

    def __iter__(self):
        return iter(self.params)

    def __contains__(self, name) -> bool:
        return name in self._by_name

    def __getitem__(self, name) -> Param:
        return self._by_name[name]

    @property
    def names(self) -> tuple:
        return tuple(self._by_name)

    def default(self, name):
        return self._by_name[name].default

    def defaults(self) -> dict:
        return {p.name: p.default for p in self.params}

    def without(self, *names) -> "ParameterTable":
        return ParameterTable(self.node, [p for p in self.params if p.name not in names], self.summary)

    def check(self, name: str, value, where: str = ""):
        """The value of one parameter, validated (:class:`ParameterValueError` names it)."""
        if name not in self._by_name:
            raise ParameterValueError(f"{where + ': ' if where else ''}{self.node} has no parameter "
                                      f"{name!r} (it has: {', '.join(self.names)})")
        return self._by_name[name].check(value, where or self.node)

    def check_all(self, values: dict, where: str = "") -> dict:
        """Every value of ``values`` validated; unknown names are errors."""
        return {k: self.check(k, v, where) for k, v in values.items()}

    def writable(self) -> tuple:
        return tuple(p.name for p in self.params if not p.read_only)


def run_id_param(plant: bool = False) -> Param:
    """The ``run_id`` parameter every node of a run has (maglev_interfaces.identity): the plant's
    is the run's identity, the others' the run they follow."""
    if plant:
        return Param("run_id", "string", "", "this run's identity, carried by every message of the "
                     "run (letters, digits, _ and -; \"\" = a fresh random one)", owner=True)
    return Param("run_id", "string", "", "the run to follow: messages of any other run are ignored "
                 "and counted (\"\" = the run the plant declares on /maglev/loop, the latest)")
