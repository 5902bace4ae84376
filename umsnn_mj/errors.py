"""Typed errors. The CLI turns each into one line on stderr and a non-zero exit."""


class UmsnnError(Exception):
    """Base class for errors a user can fix (bad input, bad config, bad file)."""

    exit_code = 2


class ConfigError(UmsnnError, ValueError):
    """A config value, override, preset or plant name is not allowed."""


class ModelError(UmsnnError):
    """An MJCF file is missing or malformed."""


class LogError(UmsnnError):
    """A log file is missing, truncated or of the wrong kind."""


class DivergenceError(UmsnnError):
    """A closed-loop run left its bounds (non-finite or too large state/torque)."""

    exit_code = 3


class ToleranceError(UmsnnError):
    """A cross-check exceeded its tolerance."""

    exit_code = 1
