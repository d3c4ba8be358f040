"""One error hierarchy for the whole project.

Every message names what was wrong, where (file, field, plugin) and how to fix it. Catch
:class:`MobilizeError` at the command line to print it without a traceback.
"""

from __future__ import annotations


class MobilizeError(Exception):
    """Base of every error the project raises on purpose."""


class GeometryError(MobilizeError, ValueError):
    """A geometric quantity had the wrong shape or was degenerate."""


class TrajectoryError(MobilizeError, ValueError):
    """A trajectory was malformed: timestamps not strictly increasing, non-unit quaternions, NaN."""


class ConfigError(MobilizeError, ValueError):
    """A run or plugin configuration is malformed or inconsistent."""


class PluginError(MobilizeError):
    """A plugin could not be found, loaded or registered."""


class UnknownPluginError(PluginError, KeyError):
    """No plugin of that kind has that name; the message lists the valid names."""

    def __str__(self) -> str:  # KeyError would quote the message
        return str(self.args[0]) if self.args else ""


class CompatibilityError(ConfigError):
    """The chosen plugins cannot work together (a task needs a capability an embodiment lacks)."""


class CheckpointError(MobilizeError, ValueError):
    """A checkpoint or dataset file is of the wrong format, truncated, or unsafe to load."""


class SafetyError(MobilizeError):
    """A safety check refused to go on (start gating failed, limits violated)."""
