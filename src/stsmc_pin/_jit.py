"""The compiler of the package's compiled code, and the scalar helpers it shares.

Every equation of the control law is written once, as a Numba function on
one joint's scalars (control/surface.py, gains.py, sta.py); a controller's
step is one compiled loop over its joints that calls them (control/bfsta.py,
baselines.py), and the array functions the tests and users call loop over
the same scalar functions. The plant's Runge-Kutta stage arithmetic around Pinocchio's ABA
is compiled the same way (simulate.py). With ``NUMBA_DISABLE_JIT=1`` the
same code runs as plain Python.

``error_model="numpy"``: IEEE arithmetic (a division by zero gives inf or
nan, as numpy does) instead of raising; no fastmath, so every operation is
rounded as written. Compiled functions are cached on disk
(``__pycache__``, or Numba's user cache when the package folder is not
writable), so only the first run after an install compiles.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from typing import Any, TypeVar, cast

import numba

F = TypeVar("F", bound=Callable[..., Any])


def jit(fn: F) -> F:
    """Compile ``fn`` in nopython mode (cached, IEEE arithmetic).

    Where Numba finds no writable cache folder, ``fn`` is compiled in each
    process instead (about 2 s at its first call).
    """
    try:
        return cast(F, numba.njit(cache=True, error_model="numpy")(fn))
    except RuntimeError:  # "cannot cache function ...: no locator available"
        return cast(F, numba.njit(error_model="numpy")(fn))


@jit
def fmax(a: float, b: float) -> float:
    """``max(a, b)`` that returns nan if either is nan (as ``np.maximum``)."""
    return a if (a >= b or a != a) else b


@jit
def fmin(a: float, b: float) -> float:
    """``min(a, b)`` that returns nan if either is nan (as ``np.minimum``)."""
    return a if (a <= b or a != a) else b


@jit
def sign(x: float) -> float:
    """-1, 0 or 1 (nan for nan), as ``np.sign``."""
    if x > 0.0:
        return 1.0
    if x < 0.0:
        return -1.0
    return x  # 0.0 or nan


@jit
def sig(x: float, a: float) -> float:
    """``sig(x)^a = |x|^a sign(x)``, the power taken of ``|x|`` only."""
    return math.copysign(abs(x) ** a, x)
