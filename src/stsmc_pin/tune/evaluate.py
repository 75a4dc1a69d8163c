"""One robust set's verdict: the objective and the constraints of a trial.

A trial's gains run on every draw of the robust set (a sweep, on the sweep
engine's executor). Its objective is the ``quantile`` of the objective
metric over the runs, plus ``chattering_weight`` times the same quantile of
``chattering_max``; the quantile is the inverted-CDF one (the smallest run
value with at least that share of the runs at or below it), so a run that
failed (infinite value) counts without turning the quantile into nan.

A trial is feasible when every constraint value is <= 0 (Optuna's rule):

* ``failed``: runs that diverged or raised (always a violation);
* ``limit_exceeded``: runs that left the URDF limits, unless
  ``allow_limit_exceeded`` (then their metrics count as they are);
* ``saturation``: the largest ``saturation_fraction`` (worst joint, worst
  run) minus ``max_saturation_fraction``, when that bound is set.
"""

from __future__ import annotations

import math
from collections import Counter
from collections.abc import Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from stsmc_pin.sweep.engine import SweepResult, run_sweep
from stsmc_pin.sweep.report import summarize
from stsmc_pin.sweep.spec import Sweep
from stsmc_pin.tune.spec import TuneSpec

#: Statuses whose metrics count (with ``allow_limit_exceeded``, also "limit_exceeded").
COUNTED = ("completed",)


@dataclass
class Evaluation:
    """The verdict of one robust set.

    Attributes:
        value: The objective (inf when a counted run has no value).
        objective_quantile: Quantile of the objective metric [its unit].
        chattering_quantile: Quantile of ``chattering_max`` [N m].
        constraints: Constraint name to value (feasible when every one <= 0).
        counts: Runs by status.
        saturation_max: Largest ``saturation_fraction`` of a run's worst joint.
        summary: The sweep engine's summary of the runs.
    """

    value: float
    objective_quantile: float
    chattering_quantile: float
    constraints: dict[str, float]
    counts: dict[str, int]
    saturation_max: float
    summary: dict[str, Any] = field(default_factory=dict)

    @property
    def feasible(self) -> bool:
        """Whether every constraint holds."""
        return all(v <= 0.0 for v in self.constraints.values())

    def to_dict(self) -> dict[str, Any]:
        """JSON-ready (infinite numbers as None)."""

        def finite(x: float) -> float | None:
            return x if math.isfinite(x) else None

        return {
            "value": finite(self.value),
            "objective_quantile": finite(self.objective_quantile),
            "chattering_quantile": finite(self.chattering_quantile),
            "constraints": dict(self.constraints),
            "feasible": self.feasible,
            "counts": dict(self.counts),
            "saturation_max": self.saturation_max,
            "summary": self.summary,
        }

    @classmethod
    def from_dict(cls, data: dict[str, Any]) -> Evaluation:
        """Read back :meth:`to_dict`."""

        def number(x: float | None) -> float:
            return math.inf if x is None else float(x)

        return cls(
            number(data["value"]),
            number(data["objective_quantile"]),
            number(data["chattering_quantile"]),
            {k: float(v) for k, v in data["constraints"].items()},
            {k: int(v) for k, v in data["counts"].items()},
            float(data["saturation_max"]),
            dict(data["summary"]),
        )


def quantile(values: Sequence[float], q: float) -> float:
    """The inverted-CDF ``q``-quantile of ``values`` (inf allowed; inf when empty)."""
    if not values:
        return math.inf
    return float(np.quantile(np.asarray(values, dtype=float), q, method="inverted_cdf"))


def _worst(values: Any) -> float | None:
    if not isinstance(values, list):
        return None
    finite = [float(v) for v in values if v is not None and math.isfinite(float(v))]
    return max(finite) if finite else None


def judge(spec: TuneSpec, result: SweepResult) -> Evaluation:
    """The verdict of a robust set's runs (the records must hold their metrics)."""
    counted = (*COUNTED, "limit_exceeded") if spec.allow_limit_exceeded else COUNTED
    counts = Counter(rec.status for rec in result.records.values())
    objective: list[float] = []
    chattering: list[float] = []
    saturation = 0.0
    for rec in result.records.values():
        if rec.metrics is not None:
            saturation = max(saturation, _worst(rec.metrics.get("saturation_fraction")) or 0.0)
        if rec.status not in counted:
            objective.append(math.inf)
            chattering.append(math.inf)
            continue
        x = rec.values.get(spec.objective)
        c = rec.values.get("chattering_max")
        objective.append(math.inf if x is None else float(x))
        chattering.append(math.inf if c is None else float(c))
    q_obj = quantile(objective, spec.quantile)
    q_chat = quantile(chattering, spec.quantile) if spec.chattering_weight > 0 else 0.0
    value = q_obj + spec.chattering_weight * q_chat if spec.chattering_weight > 0 else q_obj
    limit = counts.get("limit_exceeded", 0)
    failed = sum(n for s, n in counts.items() if s not in ("completed", "limit_exceeded"))
    constraints = {
        "failed": float(failed),
        "limit_exceeded": 0.0 if spec.allow_limit_exceeded else float(limit),
    }
    if spec.max_saturation_fraction is not None:
        constraints["saturation"] = saturation - spec.max_saturation_fraction
    return Evaluation(
        value=value,
        objective_quantile=q_obj,
        chattering_quantile=q_chat,
        constraints=constraints,
        counts=dict(sorted(counts.items())),
        saturation_max=saturation,
        summary=summarize(result.sweep, result.rows),
    )


def evaluate(spec: TuneSpec, sweep: Sweep, executor: Any = None) -> Evaluation:
    """Run a robust set on ``executor`` (as :func:`~stsmc_pin.sweep.run_sweep`) and judge it.

    Raises:
        SweepError: The executor lost runs.
        KeyboardInterrupt: Ctrl-C.
    """
    result = run_sweep(
        sweep,
        None,
        executor=executor,
        workers=1 if executor is None else None,
        keep_metrics=True,
        progress=False,
        figures=False,
    )
    return judge(spec, result)
