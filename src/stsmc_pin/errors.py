"""Exceptions raised by stsmc_pin.

Every error the package raises on bad input derives from :class:`StsmcError`,
so a caller (or the CLI) can catch one type. Messages name the offending
parameter, file or key and say what is accepted.
"""

from __future__ import annotations

from collections.abc import Sequence


class StsmcError(Exception):
    """Base class of every error raised by stsmc_pin."""


class RobotModelError(StsmcError):
    """A URDF or example robot cannot be loaded, or is outside the scope.

    The scope is fixed-base arms whose joints are revolute or prismatic.
    """


class ModelChangedError(RobotModelError):
    """A run's model file changed since the run was made (a replay would show another robot)."""


class ModelProblemsError(RobotModelError):
    """Several problems of one model file or config, reported at once.

    ``str(error)`` is one line (``"URDF arm.urdf: 3 problems: ...; ...; ..."``);
    :attr:`problems` holds them one per entry (at most
    :data:`MAX_PROBLEMS`), which the CLI prints one per line.

    Attributes:
        where: The file or key the problems belong to.
        problems: One sentence per problem.
        more: How many further problems were found and not listed.
    """

    def __init__(self, where: str, problems: list[str], more: int = 0) -> None:
        self.where = where
        self.problems = list(problems)
        self.more = more
        #: ``locked_joints`` that would lock the mimic joints with their leaders, if needed.
        self.suggested_locked_joints: tuple[str, ...] | None = None
        tail = f" (and {more} more)" if more else ""
        if len(self.problems) == 1 and not more:
            text = f"{where}: {self.problems[0]}"
        else:
            count = len(self.problems) + more
            text = f"{where}: {count} problems: {'; '.join(self.problems)}{tail}"
        super().__init__(text)


#: Problems of one model file or config listed at most, one line each.
MAX_PROBLEMS = 10


class ParameterError(StsmcError, ValueError):
    """A parameter has the wrong size, sign, type or a non-finite value."""


class ConfigError(StsmcError):
    """An experiment configuration (TOML) is invalid; the message names the key.

    Args:
        message: One problem, or several (one line each, key first).

    Attributes:
        problems: The problems, one line each.
    """

    def __init__(self, message: str | Sequence[str]) -> None:
        # A ConfigProblemsError (a model file's problems) has set its own problems.
        if not hasattr(self, "problems"):
            self.problems = [message] if isinstance(message, str) else list(message)
            message = join_problems(self.problems)
        super().__init__(message)


def join_problems(lines: Sequence[str]) -> str:
    """One line for ``lines``: the line itself, or their count then each, ``; ``-separated.

    The message stays one line (logs, ``str(error)``); the CLI prints
    :attr:`ConfigError.problems` one per line.
    """
    if len(lines) == 1:
        return lines[0]
    return f"{len(lines)} problems: " + "; ".join(lines)


class ConfigProblemsError(ModelProblemsError, ConfigError):
    """The problems of a config's model file, named by its key (``robot.urdf: URDF ...``)."""


class ResultFileError(StsmcError):
    """A saved result (``run.npz``) is missing, truncated or not a result."""


class ReplayError(StsmcError):
    """A replay cannot be built or shown (no meshcat server answering, bad run)."""


class OutputError(StsmcError):
    """An output folder cannot be written (busy, not ours, not writable, too little space)."""


def one_line(text: str) -> str:
    """``text`` with newlines and other control characters escaped, for one terminal line.

    A name read from a file (a TOML key, a joint name, a server's reply) may
    hold a newline that would fake a line of output, or an ANSI escape that
    would drive the terminal: they are shown as ``\\n``, ``\\r``, ``\\t`` and
    ``\\x1b`` instead (a backslash stays a backslash).
    """
    out = []
    for ch in text:
        code = ord(ch)
        if ch == "\n":
            out.append("\\n")
        elif ch == "\r":
            out.append("\\r")
        elif ch == "\t":
            out.append("\\t")
        elif code < 0x20 or 0x7F <= code < 0xA0 or code in (0x2028, 0x2029):
            out.append(f"\\x{code:02x}" if code < 0x100 else f"\\u{code:04x}")
        else:
            out.append(ch)
    return "".join(out)


class SweepError(StsmcError):
    """A sweep could not finish: its executor broke or lost runs (rerunning continues)."""


class MissingDependencyError(StsmcError, ImportError):
    """A feature needs an optional dependency that is not installed; the message says which extra."""


class ModelWarning(UserWarning):
    """Something about a model file that does not stop it (a missing limit, a missing mesh)."""


class RenamedKeyWarning(FutureWarning):
    """A configuration used a key's former name (still read, under its new name)."""
