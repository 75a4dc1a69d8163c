"""Robust gain tuning: ``stsmc-pin tune``, Optuna's TPE over the sweep engine.

* :mod:`~stsmc_pin.tune.spec`: the tune file (``[tune]``, ``[tune.vary]``,
  ``[tune.robust]``), checked before the first trial;
* :mod:`~stsmc_pin.tune.evaluate`: a trial's objective and constraints from
  its robust set's runs;
* :mod:`~stsmc_pin.tune.study`: :func:`run_tune`, the resumable Optuna study;
* :mod:`~stsmc_pin.tune.report`: trials.csv, best.toml, the figures and
  report.md (preset against tuned on a held-out robust set).

Optuna is an optional dependency: ``pip install "stsmc_pin[tune]"``.
"""

from stsmc_pin.tune.evaluate import Evaluation, evaluate, judge
from stsmc_pin.tune.spec import OBJECTIVES, TUNE_KINDS, TuneParam, TuneSpec
from stsmc_pin.tune.study import TuneResult, best_trial, run_tune

__all__ = [
    "OBJECTIVES",
    "TUNE_KINDS",
    "Evaluation",
    "TuneParam",
    "TuneResult",
    "TuneSpec",
    "best_trial",
    "evaluate",
    "judge",
    "run_tune",
]
