"""Message classes by type name, resolved only among the installed ROS interface packages.

A type name comes from outside: a log's schema (the replay), a publisher on the domain (the
recorder's discovery). Importing the module it names would run any installed Python module
(a schema ``this/msg/Foo`` would ``import this``), so a name is taken only when it is spelled as
ROS spells message types (``package/msg/Type``: a lower-case package name, ``msg``, a CamelCase
type) and the package registers that very message in the ament index (resource
``rosidl_interfaces``, which every ``rosidl`` package installs). Anything else is an
:class:`UnknownType`: the caller skips it and counts it.
"""
from __future__ import annotations

import importlib
import re

from maglev_core.errors import MaglevError

#: ``package/msg/Type`` as ROS names message types (REP 144 package names, CamelCase types)
TYPE_NAME = re.compile(r"^([a-z][a-z0-9_]{0,62})/msg/([A-Z][A-Za-z0-9]{0,62})$")


class UnknownType(MaglevError, ValueError):
    """A type name that is not a message of an installed ROS interface package (the message
    says which and why)."""


def _registered(package: str, name: str) -> bool:
    from ament_index_python import get_resource
    from ament_index_python.packages import PackageNotFoundError
    try:
        content, _ = get_resource("rosidl_interfaces", package)
    except (LookupError, PackageNotFoundError):
        return False
    files = set(content.split())
    return f"msg/{name}.msg" in files or f"msg/{name}.idl" in files


def message_class(type_name: str):
    """The Python class of ROS message ``type_name`` (``sensor_msgs/msg/JointState``), or
    :class:`UnknownType`; imports nothing but the message module of a registered package."""
    m = TYPE_NAME.match(type_name if isinstance(type_name, str) else "")
    if m is None:
        raise UnknownType(f"{type_name!r} is not a ROS message type name (package/msg/Type)")
    package, name = m.groups()
    if not _registered(package, name):
        raise UnknownType(f"{type_name}: no installed ROS interface package registers that message")
    try:
        return getattr(importlib.import_module(f"{package}.msg"), name)
    except (ImportError, AttributeError) as exc:
        raise UnknownType(f"{type_name}: its Python type support does not load ({exc})") from None
