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
from typing import Any

from stsmc_pin.config import SECTIONS, Experiment, _describe, _Table, read_toml, to_toml
from stsmc_pin.config.schema import current_keys, current_tables
from stsmc_pin.errors import ConfigError
from stsmc_pin.sweep.runs import METRIC_COLUMNS
from stsmc_pin.sweep.spec import Sweep, _is_number, _lookup, set_key

#: Distributions of ``[tune.vary]``.
TUNE_KINDS = ("uniform", "loguniform")
#: Objectives: a metric column of runs.csv (worst joint of each run).
OBJECTIVES = METRIC_COLUMNS
#: Default ``[tune]`` values.
DEFAULT_TRIALS = 30
DEFAULT_OBJECTIVE = "rms_error_max"
DEFAULT_QUANTILE = 0.9
DEFAULT_ROBUST_SAMPLES = 8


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
    if not isinstance(key, str) or "." not in key or key.split(".")[0] not in SECTIONS:
        raise ConfigError(
            f"{name}: expected a dotted configuration key whose first part is a table "
            f'({", ".join(SECTIONS)}), e.g. "controller.beta"'
        )
    if not isinstance(entry, dict):
        raise ConfigError(
            f"{name}: expected a table with one of {', '.join(TUNE_KINDS)}, "
            f"e.g. {{ loguniform = [5.0, 100.0] }}, got {_describe(entry)}"
        )
    unknown = [k for k in entry if k not in (*TUNE_KINDS, "per_joint")]
    if unknown:
        raise ConfigError(
            f"{name}.{unknown[0]}: unknown; accepted: {', '.join(TUNE_KINDS)}, per_joint"
        )
    kinds = [k for k in entry if k in TUNE_KINDS]
    if len(kinds) != 1:
        raise ConfigError(
            f"{name}: expected exactly one of {', '.join(TUNE_KINDS)}, got "
            f"{', '.join(kinds) if kinds else 'none'}"
        )
    kind = kinds[0]
    bounds = entry[kind]
    where = f"{name}.{kind}"
    if not isinstance(bounds, list) or len(bounds) != 2 or not all(_is_number(b) for b in bounds):
        raise ConfigError(f"{where}: expected [lo, hi], two finite numbers, got {bounds!r}")
    low, high = float(bounds[0]), float(bounds[1])
    if not low < high:
        raise ConfigError(f"{where}: expected lo < hi, got [{low:g}, {high:g}]")
    if kind == "loguniform" and low <= 0.0:
        raise ConfigError(f"{where}: expected 0 < lo < hi, got [{low:g}, {high:g}]")
    per_joint = entry.get("per_joint", False)
    if not isinstance(per_joint, bool):
        raise ConfigError(f"{name}.per_joint: expected true or false, got {_describe(per_joint)}")
    return TuneParam(key, kind, low, high, nv if per_joint else 0)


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
        tables = current_tables({k: v for k, v in data.items() if k != "tune"})
        reader = _Table("tune", table)
        trials = reader.integer("trials", DEFAULT_TRIALS, low=1)
        seed = reader.integer("seed", 0, low=0)
        objective = reader.string("objective", DEFAULT_OBJECTIVE, OBJECTIVES)
        quantile = reader.number("quantile", DEFAULT_QUANTILE, low=0.0, low_open=True)
        if quantile > 1.0:
            raise ConfigError(f"tune.quantile: expected a number in (0, 1], got {quantile:g}")
        weight = reader.number("chattering_weight", 0.0, low=0.0)
        allow = reader.raw("allow_limit_exceeded")
        if allow is None:
            allow = False
        if not isinstance(allow, bool):
            raise ConfigError(
                f"tune.allow_limit_exceeded: expected true or false, got {_describe(allow)}"
            )
        saturation = (
            reader.number("max_saturation_fraction", 0.0, low=0.0)
            if reader.has("max_saturation_fraction")
            else None
        )
        if saturation is not None and saturation > 1.0:
            raise ConfigError(
                f"tune.max_saturation_fraction: expected a number in [0, 1], got {saturation:g}"
            )
        vary = reader.raw("vary")
        robust_table = reader.raw("robust")
        reader.finish()
        if not isinstance(vary, dict) or not vary:
            raise ConfigError(
                "tune.vary: expected a table of the dotted keys to tune, "
                'e.g. "controller.beta" = { loguniform = [5.0, 100.0] }'
                if vary is None or vary == {}
                else f"tune.vary: expected a table of dotted keys, got {_describe(vary)}"
            )
        vary = current_keys(vary, "tune.vary")
        experiment = Experiment.from_dict(tables, base)
        nv = experiment.robot.nv
        params = tuple(_parse_param(k, v, nv) for k, v in vary.items())
        for p in params:
            for end in (p.low, p.high):
                value: float | list[float] = [end] * p.width if p.width else end
                try:
                    Experiment.from_dict(set_key(tables, p.key, value), base)
                except ConfigError as exc:
                    raise ConfigError(
                        f'tune.vary."{p.key}": the value {end:g} is refused: {exc}'
                    ) from None
        robust, holdout = _robust_sets(robust_table, tables, base, seed, {p.key for p in params})
        return cls(
            tables=tables,
            base_dir=base,
            trials=trials,
            seed=seed,
            objective=objective,
            quantile=float(quantile),
            chattering_weight=float(weight),
            allow_limit_exceeded=allow,
            max_saturation_fraction=None if saturation is None else float(saturation),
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
    table: object, tables: dict[str, Any], base: Path, seed: int, tuned: set[str]
) -> tuple[Sweep, Sweep]:
    """The robust set of every trial and the held-out one, from ``[tune.robust]``."""
    if table is None:
        table = {}
    reader = _Table("tune.robust", table)
    samples = reader.integer("samples", DEFAULT_ROBUST_SAMPLES, low=1)
    robust_seed = reader.integer("seed", seed, low=0)
    holdout_seed = reader.integer("holdout_seed", robust_seed + 1, low=0)
    holdout_samples = reader.integer("holdout_samples", samples, low=1)
    bound = reader.raw("success_bound")
    vary = reader.raw("vary")
    reader.finish()
    if holdout_seed == robust_seed:
        raise ConfigError(
            f"tune.robust.holdout_seed: must differ from the robust set's seed ({robust_seed}), "
            "so that the report's set is one the tuning never saw"
        )
    if vary is None:
        vary = {}
    if not isinstance(vary, dict):
        raise ConfigError(
            f"tune.robust.vary: expected a table of dotted keys, got {_describe(vary)}"
        )
    vary = current_keys(vary, "tune.robust.vary")
    both = sorted(tuned & set(vary))
    if both:
        raise ConfigError(
            f'tune.robust.vary."{both[0]}": is also tuned in [tune.vary]; a key is either tuned '
            "or uncertain"
        )
    sweep_table: dict[str, Any] = {"samples": samples, "seed": robust_seed, "vary": vary}
    if bound is not None:
        sweep_table["success_bound"] = bound
    try:
        robust = Sweep.from_dict({**tables, "sweep": sweep_table}, base)
    except ConfigError as exc:
        text = str(exc)
        if text.startswith("sweep."):
            text = "tune.robust." + text.removeprefix("sweep.")
        raise ConfigError(text) from None
    holdout = dataclasses.replace(robust, seed=holdout_seed, samples=holdout_samples)
    return robust, holdout
