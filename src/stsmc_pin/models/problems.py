"""Collect every problem of a model file before refusing it, so one run shows them all."""

from __future__ import annotations

import warnings
from collections.abc import Sequence

from stsmc_pin.errors import MAX_PROBLEMS, ModelProblemsError, ModelWarning

#: The warnings stated so far in this process (a model is loaded several times per run).
_STATED: set[str] = set()


def warn_once(text: str) -> None:
    """Warn (:class:`~stsmc_pin.errors.ModelWarning`) unless this text was stated already."""
    if text in _STATED:
        return
    _STATED.add(text)
    warnings.warn(text, ModelWarning, stacklevel=3)


def unlimited_warning(path: object, label: str, joints: Sequence[str]) -> str:
    """The warning of a model file without a ``label`` (effort, velocity) limit on ``joints``."""
    plural = "s" if len(joints) > 1 else ""
    return f"{path}: no {label} limit on joint{plural} {', '.join(joints)} (taken as unlimited)"


class Problems:
    """The problems found so far in one model file or config.

    Args:
        where: The file or key, for the message (``"URDF /a/arm.urdf"``).
    """

    def __init__(self, where: str) -> None:
        self.where = where
        self.items: list[str] = []

    def add(self, text: str) -> None:
        """Record one problem (one sentence, no newline)."""
        self.items.append(text)

    def __bool__(self) -> bool:
        return bool(self.items)

    def raise_if_any(self, suggested_locked_joints: tuple[str, ...] | None = None) -> None:
        """Raise every problem recorded, at most :data:`MAX_PROBLEMS` listed.

        Args:
            suggested_locked_joints: The ``locked_joints`` that would lock
                the model's mimic joints with their leaders, if that is a
                problem (kept on the error for ``stsmc-pin check``).

        Raises:
            ModelProblemsError: At least one problem was recorded.
        """
        if self.items:
            unique = list(dict.fromkeys(self.items))
            error = ModelProblemsError(
                self.where, unique[:MAX_PROBLEMS], max(0, len(unique) - MAX_PROBLEMS)
            )
            error.suggested_locked_joints = suggested_locked_joints
            raise error
