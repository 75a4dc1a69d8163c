"""The tune file: an experiment configuration plus a ``[tune]`` table.

::

    [robot]
    example = "ur5"

    [tune]
    trials = 30                       # Optuna trials (a larger number continues a study)
    seed = 0                          # the sampler's seed
    objective = "rms_error_max"       # a metric column of a sweep's runs.csv
    quantile = 0.9                    # of the objective over a trial's robust set
    chattering_weight = 0.0           # [rad / (N m)]: adds w * quantile of chattering_max
    allow_limit_exceeded = false      # a run leaving the URDF limits makes a trial infeasible
    max_saturation_fraction = 0.05    # optional: worst joint's share of saturated samples

    [tune.vary]                       # the parameters searched, dotted keys
    "controller.beta" = { loguniform = [5.0, 100.0] }
    "controller.k2.b" = { loguniform = [20.0, 2000.0] }

    [tune.robust]                     # every trial runs this robust set
    samples = 8
    seed = 0                          # the robust set's draws (default: tune.seed)
    holdout_seed = 1                  # the report's fresh set (default: seed + 1)
    holdout_samples = 8               # its size (default: samples)

    [tune.robust.vary]                # as [sweep.vary]
    "plant.mass_scale" = { uniform = [0.8, 1.5] }
    "plant.friction" = { uniform = [0.0, 5.0] }

A tuned value is set into the tables as one number (every joint), or with
``per_joint = true`` as one Optuna parameter per joint (named ``key[j]``).
Everything is checked before the first trial: the keys, the ranges, the
configuration built at both ends of every range, and the robust set.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Mapping
from dataclasses import dataclass
from pathlib import Path
from typing import Annotated, Any

from pydantic import BeforeValidator, Field

from stsmc_pin.config import Experiment, _describe, read_toml, to_toml
from stsmc_pin.config.schema import current_keys, current_tables, validated
from stsmc_pin.errors import ConfigError
from stsmc_pin.fields import (
    Count,
    Flag,
    NonNegative,
    Params,
    Positive,
    PositiveCount,
    check_number,
    choice_field,
)
from stsmc_pin.sweep.runs import METRIC_COLUMNS
from stsmc_pin.sweep.spec import (
    DottedKeys,
    Sweep,
    _is_number,
    _lookup,
    check_value,
    set_key,
    value_range,
    vary_entry,
)

#: Distributions of ``[tune.vary]``.
TUNE_KINDS = ("uniform", "loguniform")
#: Objectives: a metric column of runs.csv (worst joint of each run).
OBJECTIVES = METRIC_COLUMNS
#: Default ``[tune]`` values.
DEFAULT_TRIALS = 30
DEFAULT_OBJECTIVE = "rms_error_max"
DEFAULT_QUANTILE = 0.9
DEFAULT_ROBUST_SAMPLES = 8


#: A number in (0, 1].
Quantile = Annotated[
    float,
    Field(gt=0.0, le=1.0),
    BeforeValidator(
        lambda v: check_number(
            v, low=0.0, low_open=True, valid=lambda x: x <= 1.0, accepts="in (0, 1]"
        )
    ),
]
#: A number in [0, 1].
Fraction = Annotated[
    float,
    Field(ge=0.0, le=1.0),
    BeforeValidator(
        lambda v: check_number(v, low=0.0, valid=lambda x: x <= 1.0, accepts="in [0, 1]")
    ),
]


class TuneRobustTable(Params):
    """``[tune.robust]``: the robust set every trial runs, and the report's held-out set."""

    samples: PositiveCount = Field(
        DEFAULT_ROBUST_SAMPLES, description="draws of the robust set each trial runs"
    )
    seed: Count | None = Field(
        None, description="seed of those draws, the same set for every trial (tune.seed)"
    )
    holdout_seed: Count | None = Field(
        None, description="seed of the report's held-out set, which must differ (seed + 1)"
    )
    holdout_samples: PositiveCount | None = Field(
        None, description="draws of the held-out set (samples)"
    )
    success_bound: Positive | None = Field(
        None, description="[rad] as sweep.success_bound, for the report's success rate"
    )
    vary: DottedKeys = Field(
        default_factory=dict,
        description='the uncertainty, exactly as [sweep.vary]: "KEY" = { uniform = [lo, hi] }, '
        "... (a key is tuned or uncertain, not both)",
    )


class TuneTable(Params):
    """``[tune]``: the search (Optuna's TPE), its objective and its constraints."""

    trials: PositiveCount = Field(
        DEFAULT_TRIALS,
        description="completed trials the study should hold (a larger number continues a study)",
    )
    seed: Count = Field(0, description="seed of the TPE sampler")
    objective: choice_field(OBJECTIVES) = Field(  # type: ignore[valid-type]
        DEFAULT_OBJECTIVE,
        description="a metric column of a sweep's runs.csv: rms_error_max, max_error_max [rad], "
        "peak_torque_max, chattering_max [N m] (worst joint of each run)",
    )
    quantile: Quantile = Field(
        DEFAULT_QUANTILE,
        description="the quantile of the objective over a trial's robust set (inverted CDF: 1 "
        "is the worst run)",
    )
    chattering_weight: NonNegative = Field(
        0.0,
        description="[objective unit / (N m)]: adds this times the same quantile of chattering_max",
    )
    allow_limit_exceeded: Flag = Field(
        False,
        description="false: a run that leaves the URDF position or velocity limits makes its "
        "trial infeasible",
    )
    max_saturation_fraction: Fraction | None = Field(
        None,
        description="largest share of samples at a torque limit (worst joint, worst run) of a "
        "feasible trial",
    )
    vary: DottedKeys = Field(
        default_factory=dict,
        description='required: "KEY" = { uniform = [lo, hi] } or { loguniform = [lo, hi] } (0 < '
        "lo); per_joint = true searches one value per joint (KEY[j]), else one value for every "
        "joint",
    )
    robust: TuneRobustTable = Field(
        default_factory=lambda: TuneRobustTable.model_validate({}),
        description="the robust set ([tune.robust])",
    )


@dataclass(frozen=True)
class TuneParam:
    """One entry of ``[tune.vary]``: a configuration key Optuna searches.

    Attributes:
        key: Dotted configuration key, e.g. ``"controller.beta"``.
        kind: ``"uniform"`` or ``"loguniform"``.
        low: Lower end of the range (in the key's unit).
        high: Upper end of the range (in the key's unit).
        width: 0: one value for every joint; n: one parameter per joint.
    """

    key: str
    kind: str
    low: float
    high: float
    width: int = 0

    @property
    def names(self) -> list[str]:
        """The Optuna parameter names: ``key``, or ``key[0]`` ... ``key[n-1]``."""
        if self.width == 0:
            return [self.key]
        return [f"{self.key}[{j}]" for j in range(self.width)]

    def value(self, params: Mapping[str, float]) -> float | list[float]:
        """The key's value in the configuration for Optuna's ``params``."""
        if self.width == 0:
            return float(params[self.key])
        return [float(params[name]) for name in self.names]

    def to_dict(self) -> dict[str, Any]:
        """The ``[tune.vary]`` entry, every default spelled out."""
        return {self.kind: [self.low, self.high], "per_joint": self.width > 0}


def _parse_param(key: object, entry: object, nv: int) -> TuneParam:
    name = f'tune.vary."{key}"'
    key, entry, kind, per_joint = vary_entry(
        name, key, entry, TUNE_KINDS, per_joint=False, example=("controller.beta", "loguniform")
    )
    low, high = value_range(f"{name}.{kind}", kind, entry[kind], strict=True)
    return TuneParam(key, kind, low, high, nv if per_joint else 0)


def _split_tune_table(data: object) -> tuple[dict[str, Any], dict[str, Any]]:
    """A tune file's experiment tables (current names) and its ``[tune]`` table."""
    if not isinstance(data, Mapping):
        raise ConfigError(f"tune file: expected tables, got {_describe(data)}")
    if "sweep" in data:
        raise ConfigError(
            "sweep: a tune file has no [sweep] table; put the robust set in [tune.robust]"
        )
    table = data.get("tune")
    if not isinstance(table, dict):
        raise ConfigError(
            "tune: a tune file needs a [tune] table (trials, [tune.vary], [tune.robust])"
            if table is None
            else f"tune: expected a table, got {_describe(table)}"
        )
    return current_tables({k: v for k, v in data.items() if k != "tune"}), table


def _tuned(
    vary: Mapping[str, Any], tables: Mapping[str, Any], base: Path, nv: int
) -> tuple[TuneParam, ...]:
    """The ``[tune.vary]`` keys, each checked at both ends of its range."""
    if not vary:
        raise ConfigError(
            "tune.vary: expected a table of the dotted keys to tune, "
            'e.g. "controller.beta" = { loguniform = [5.0, 100.0] }'
        )
    params = tuple(_parse_param(k, v, nv) for k, v in current_keys(vary, "tune.vary").items())
    for p in params:
        for end in (p.low, p.high):
            check_value(
                tables, base, p.key, [end] * p.width if p.width else end, "tune.vary", f"{end:g}"
            )
    return params


@dataclass(frozen=True)
class TuneSpec:
    """A validated tune file.

    Build it with :meth:`from_toml` or :meth:`from_dict`.

    Attributes:
        tables: The experiment tables as given (no ``[tune]``).
        base_dir: Folder that relative paths of ``tables`` resolve from.
        trials: Completed trials the study should hold.
        seed: Seed of the sampler.
        objective: Metric column minimized (see :data:`OBJECTIVES`).
        quantile: Quantile of the objective over a trial's robust set, in (0, 1].
        chattering_weight: Weight of the quantile of ``chattering_max``
            added to the objective [rad / (N m)] (with the default objective).
        allow_limit_exceeded: Whether a run that left the URDF limits is
            acceptable; if not, it makes its trial infeasible.
        max_saturation_fraction: Largest share of samples at a torque limit
            (worst joint, worst run) of a feasible trial; None: no bound.
        params: The searched keys, in file order.
        robust: The robust set of every trial (its tables are :attr:`tables`).
        holdout: The report's held-out robust set (another seed).
        nv: Joints of the robot.
        path: The tune file, when read from one.
    """

    tables: dict[str, Any]
    base_dir: Path
    trials: int
    seed: int
    objective: str
    quantile: float
    chattering_weight: float
    allow_limit_exceeded: bool
    max_saturation_fraction: float | None
    params: tuple[TuneParam, ...]
    robust: Sweep
    holdout: Sweep
    nv: int
    path: Path | None = None

    @classmethod
    def from_toml(cls, path: str | Path) -> TuneSpec:
        """Read and check a tune file (relative paths resolve from its folder).

        Raises:
            ConfigError: The first bad key or value, named.
        """
        path = Path(path).resolve()
        spec = cls.from_dict(read_toml(path), path.parent)
        return dataclasses.replace(spec, path=path)

    @classmethod
    def from_dict(cls, data: Mapping[str, Any], base_dir: str | Path | None = None) -> TuneSpec:
        """Check a parsed tune file: every key, every range, and the robust sets.

        The configuration is built with each tuned key at both ends of its
        range (the other keys as given), so a value the configuration
        refuses fails here, before any trial, with the key named.

        Raises:
            ConfigError: The first bad key or value, named.
        """
        base = Path.cwd() if base_dir is None else Path(base_dir)
        tables, table = _split_tune_table(data)
        tune = validated(TuneTable, "tune", table, None)
        nv = Experiment.from_dict(tables, base).robot.nv
        params = _tuned(tune.vary, tables, base, nv)
        robust, holdout = _robust_sets(tune, tables, base, {p.key for p in params})
        return cls(
            tables=tables,
            base_dir=base,
            trials=tune.trials,
            seed=tune.seed,
            objective=tune.objective,
            quantile=tune.quantile,
            chattering_weight=tune.chattering_weight,
            allow_limit_exceeded=tune.allow_limit_exceeded,
            max_saturation_fraction=tune.max_saturation_fraction,
            params=params,
            robust=robust,
            holdout=holdout,
            nv=nv,
        )

    @property
    def param_names(self) -> list[str]:
        """Every Optuna parameter name, in file order."""
        return [name for p in self.params for name in p.names]

    def trial_tables(self, params: Mapping[str, float]) -> dict[str, Any]:
        """The experiment tables with Optuna's ``params`` set."""
        tables: dict[str, Any] = self.tables
        for p in self.params:
            tables = set_key(tables, p.key, p.value(params))
        return tables

    def trial_sweep(self, params: Mapping[str, float] | None, holdout: bool = False) -> Sweep:
        """The robust set (or the held-out one) of ``params``; None: the gains as given."""
        sweep = self.holdout if holdout else self.robust
        tables = self.tables if params is None else self.trial_tables(params)
        return dataclasses.replace(sweep, tables=tables, path=None)

    def preset_params(self) -> dict[str, float] | None:
        """The configuration's own values of the tuned keys, as Optuna parameters.

        None when one of them is outside its range, or differs between
        joints for a key tuned as one value.
        """
        config = Experiment.from_dict(self.tables, self.base_dir).config
        out: dict[str, float] = {}
        for p in self.params:
            _, value = _lookup(config, p.key)
            values = value if isinstance(value, list) else [value] * max(p.width, 1)
            if not all(_is_number(v) for v in values):
                return None
            if p.width == 0 and len(set(values)) != 1:
                return None
            if p.width and len(values) != p.width:
                return None
            if not all(p.low <= float(v) <= p.high for v in values):
                return None
            for name, v in zip(p.names, values if p.width else values[:1], strict=True):
                out[name] = float(v)
        return out

    def to_dict(self) -> dict[str, Any]:
        """The ``[tune]`` table, every default spelled out."""
        table: dict[str, Any] = {
            "trials": self.trials,
            "seed": self.seed,
            "objective": self.objective,
            "quantile": self.quantile,
            "chattering_weight": self.chattering_weight,
            "allow_limit_exceeded": self.allow_limit_exceeded,
        }
        if self.max_saturation_fraction is not None:
            table["max_saturation_fraction"] = self.max_saturation_fraction
        table["vary"] = {p.key: p.to_dict() for p in self.params}
        robust: dict[str, Any] = {
            "samples": self.robust.samples,
            "seed": self.robust.seed,
            "holdout_seed": self.holdout.seed,
            "holdout_samples": self.holdout.samples,
        }
        if self.robust.success_bound is not None:
            robust["success_bound"] = self.robust.success_bound
        robust["vary"] = {v.key: v.to_dict() for v in self.robust.vary}
        table["robust"] = robust
        return table

    def to_toml(self) -> str:
        """The tune file, resolved: every ``[tune]`` default spelled out, paths absolute."""
        tables = self.robust.to_toml()  # the experiment tables with absolute paths
        resolved = {k: v for k, v in _loads(tables).items() if k != "sweep"}
        origin = f" Resolved from {self.path}." if self.path else ""
        return to_toml({**resolved, "tune": self.to_dict()}, header=f"stsmc-pin tune.{origin}")


def _loads(text: str) -> dict[str, Any]:
    from stsmc_pin.config import tomllib

    return dict(tomllib.loads(text))


def _robust_sets(
    tune: TuneTable, tables: dict[str, Any], base: Path, tuned: set[str]
) -> tuple[Sweep, Sweep]:
    """The robust set of every trial and the held-out one, from ``[tune.robust]``."""
    table = tune.robust
    robust_seed = tune.seed if table.seed is None else table.seed
    holdout_seed = robust_seed + 1 if table.holdout_seed is None else table.holdout_seed
    if holdout_seed == robust_seed:
        raise ConfigError(
            f"tune.robust.holdout_seed: must differ from the robust set's seed ({robust_seed}), "
            "so that the report's set is one the tuning never saw"
        )
    vary = current_keys(table.vary, "tune.robust.vary")
    both = sorted(tuned & set(vary))
    if both:
        raise ConfigError(
            f'tune.robust.vary."{both[0]}": is also tuned in [tune.vary]; a key is either tuned '
            "or uncertain"
        )
    sweep_table: dict[str, Any] = {"samples": table.samples, "seed": robust_seed, "vary": vary}
    if table.success_bound is not None:
        sweep_table["success_bound"] = table.success_bound
    try:
        robust = Sweep.from_dict({**tables, "sweep": sweep_table}, base)
    except ConfigError as exc:
        text = str(exc)
        if text.startswith("sweep."):
            text = "tune.robust." + text.removeprefix("sweep.")
        raise ConfigError(text) from None
    samples = table.samples if table.holdout_samples is None else table.holdout_samples
    holdout = dataclasses.replace(robust, seed=holdout_seed, samples=samples)
    return robust, holdout
