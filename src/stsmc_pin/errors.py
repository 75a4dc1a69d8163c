"""Exceptions raised by stsmc_pin.

Every error the package raises on bad input derives from :class:`StsmcError`,
so a caller (or the CLI) can catch one type. Messages name the offending
parameter, file or key and say what is accepted.
"""

from __future__ import annotations


class StsmcError(Exception):
    """Base class of every error raised by stsmc_pin."""


class RobotModelError(StsmcError):
    """A URDF or example robot cannot be loaded, or is outside the scope.

    The scope is fixed-base arms whose joints are revolute or prismatic.
    """


class ParameterError(StsmcError, ValueError):
    """A parameter has the wrong size, sign, type or a non-finite value."""


class ConfigError(StsmcError):
    """An experiment configuration (TOML) is invalid; the message names the key."""


class ResultFileError(StsmcError):
    """A saved result (``run.npz``) is missing, truncated or not a result."""


class ReplayError(StsmcError):
    """A replay cannot be built or shown (no meshcat server answering, bad run)."""
