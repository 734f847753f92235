"""The project's exceptions: a small hierarchy over the built-ins.

Every error a user can cause (bad parameters, a bad scenario file, a bad
reference) is one of these, with a one-line message that names the field and
the reason, so the CLI can print it and exit non-zero without a traceback.
"""


class CmdError(Exception):
    """Base class of every cmd_drake error."""


class ParameterError(CmdError, ValueError):
    """A robot parameter is invalid (names the field and the reason)."""


class ScenarioError(CmdError, ValueError):
    """A scenario file or its contents is invalid."""


class DomainError(CmdError, ValueError):
    """A state or reference lies outside where a map or controller is defined."""
