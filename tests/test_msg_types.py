"""Type names from outside (a log's schema, a publisher on the domain) resolve only to messages
of installed ROS interface packages: nothing else named in a file or on the graph is imported."""
import subprocess
import sys

import pytest

from maglev_interfaces.msg_types import UnknownType, message_class


def test_a_registered_message_resolves():
    from sensor_msgs.msg import JointState
    assert message_class("sensor_msgs/msg/JointState") is JointState
    from std_msgs.msg import String
    assert message_class("std_msgs/msg/String") is String


@pytest.mark.parametrize("name", [
    "this/msg/Foo",                   # an installed Python module that is no interface package
    "os/msg/Path", "json/msg/Decoder",
    "sensor_msgs/msg/NotAType",       # a registered package, an unregistered message
    "std_msgs/srv/Empty",             # not a message
    "sensor_msgs/msg/joint_state", "Sensor_msgs/msg/JointState", "../sensor_msgs/msg/JointState",
    "sensor_msgs.msg.JointState", "sensor_msgs/msg/JointState/extra", "", "a" * 300, None, 42,
])
def test_anything_else_is_an_unknown_type_and_imports_nothing(name):
    with pytest.raises(UnknownType):
        message_class(name)


def test_a_schema_naming_a_module_does_not_import_it():
    """In a fresh interpreter: ``this/msg/Foo`` is refused and ``this`` never imported (its
    import would print the Zen of Python)."""
    code = ("import sys\nfrom maglev_interfaces.msg_types import UnknownType, message_class\n"
            "for n in ('this/msg/Foo', 'antigravity/msg/Fly'):\n"
            "    try:\n        message_class(n)\n    except UnknownType:\n        pass\n"
            "print('this' in sys.modules, 'antigravity' in sys.modules)\n")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=60)
    assert out.returncode == 0, out.stderr
    assert out.stdout.strip() == "False False"
    assert "Zen of Python" not in out.stdout
