"""The project's exceptions: one base, one rule.

Every error the project raises on purpose derives from :class:`MaglevError`. Its message
names what is wrong (the file, the key, the topic, the value), and every command line and
node ``main`` reports it as one line with exit status :attr:`MaglevError.exit_code` (2, a
usage or input error); anything else that escapes is a bug (exit status 1, with a traceback
on request). The core's own errors are defined here; the packages above derive theirs from
:class:`MaglevError` beside the code that raises them (``LogError``, ``CdrError``,
``HistoryError``, ``PlantError``, ``RecorderError``, ``ReplayError``, ``RunError``,
``CliError``).
"""
from __future__ import annotations


class MaglevError(Exception):
    """An error with a message that names its cause; reported as one line, exit status 2."""

    #: the exit status of a command line or a node that ends with this error
    exit_code = 2


class ParameterError(MaglevError, ValueError):
    """A parameter file is missing, malformed or physically invalid.

    The message names the file, the key and the expected unit.
    """


class ScenarioError(MaglevError, ValueError):
    """A scenario file is malformed; the message names file and key."""


class GuidewayError(MaglevError, ValueError):
    """A guideway description is malformed; the message names the file/key."""


class UncertaintyError(MaglevError, ValueError):
    """A malformed uncertainty file; the message names the file, the key and the value."""


class MissingExtra(MaglevError, ImportError):
    """An optional dependency of a study is not installed; the message names the extra."""


class EventError(MaglevError, ValueError):
    """An unsteady aerodynamic event that cannot be built; the message names the field and value."""
