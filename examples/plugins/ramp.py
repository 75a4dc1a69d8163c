"""A plugin that declares the reference kind "ramp": ``q_ref = start + slope t``.

Load it with ``stsmc-pin --plugin examples/plugins/ramp.py run examples/plugins/ramp.toml``
(docs/extending.md).
"""

from __future__ import annotations

from typing import Any

import numpy as np
from pydantic import Field

from stsmc_pin.fields import PerJoint
from stsmc_pin.reference import REFERENCES, ReferenceContext, ReferenceParams


class Ramp:
    """``q_ref = start + slope t`` per joint; at constant velocity, no acceleration."""

    def __init__(self, start: np.ndarray, slope: np.ndarray) -> None:
        self.nv = start.shape[0]
        self.start, self.slope = start, slope
        self._q, self._a = np.empty(self.nv), np.zeros(self.nv)

    def sample(self, t: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        np.add(self.start, self.slope * t, out=self._q)
        return self._q, self.slope, self._a

    def describe(self) -> dict[str, Any]:
        return {"kind": "ramp", "start": self.start.tolist(), "slope": self.slope.tolist()}


@REFERENCES.register("ramp")
class RampParams(ReferenceParams):
    """The keys of ``[reference] kind = "ramp"``."""

    slope: PerJoint = Field(0.1, description="[rad/s]")
    start: PerJoint | None = Field(None, description="[rad] (initial_q)")

    def build(self, ctx: ReferenceContext) -> Ramp:
        start = ctx.q0 if self.start is None else self.start
        return Ramp(
            np.broadcast_to(np.asarray(start, dtype=float), (ctx.nv,)).copy(),
            np.broadcast_to(np.asarray(self.slope, dtype=float), (ctx.nv,)).copy(),
        )
