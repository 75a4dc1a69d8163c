"""Parameter sweeps and Monte Carlo studies: ``stsmc-pin sweep``.

* :mod:`~stsmc_pin.sweep.spec`: the sweep file and run i's drawn values;
* :mod:`~stsmc_pin.sweep.runs`: one run (what a worker executes) and runs.csv;
* :mod:`~stsmc_pin.sweep.engine`: :func:`run_sweep` on a local pool, a Dask
  cluster or any :class:`concurrent.futures.Executor`, resumable;
* :mod:`~stsmc_pin.sweep.report`: summary.json (success rate with a Wilson
  interval) and the figures.
"""

from stsmc_pin.errors import SweepError
from stsmc_pin.sweep.engine import LocalPool, SweepResult, default_workers, run_sweep
from stsmc_pin.sweep.report import summarize, wilson_interval
from stsmc_pin.sweep.runs import METRIC_COLUMNS, RunRecord, RunTask, execute
from stsmc_pin.sweep.spec import DISTRIBUTIONS, Sweep, Vary

__all__ = [
    "DISTRIBUTIONS",
    "LocalPool",
    "METRIC_COLUMNS",
    "RunRecord",
    "RunTask",
    "Sweep",
    "SweepError",
    "SweepResult",
    "Vary",
    "default_workers",
    "execute",
    "run_sweep",
    "summarize",
    "wilson_interval",
]
