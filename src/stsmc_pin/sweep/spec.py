"""The sweep file: an experiment configuration plus a ``[sweep]`` table, and run i's values.

::

    [robot]
    example = "panda"

    [sweep]
    samples = 200            # random draws per grid point (1 if absent)
    seed = 7                 # run i's draws depend only on (seed, i)
    success_bound = 0.01     # optional [rad]: success also needs max |e| after 1 s <= bound

    [sweep.vary]
    "plant.mass_scale" = { uniform = [0.8, 1.5] }                 # one draw per joint
    "controller.beta" = { loguniform = [1, 100], per_joint = false }
    "simulation.initial_q" = { normal = [0.0, 0.05] }
    "faults.delay" = { choice = [0, 1] }
    "controller.discretization" = { grid = ["implicit", "implicit-dc"] }

Run ``i`` is grid point ``i // samples`` (grids form a cartesian product, the
first grid key varying slowest) and draw ``i % samples``; its random values
come from ``numpy.random.SeedSequence(seed, spawn_key=(i,))`` (the ``i``-th
child of ``SeedSequence(seed).spawn``), drawn key by key in file order. The
drawn values are set into the experiment tables as written in the file, as if
the user had typed them there, so defaults that follow other keys (e.g.
a quintic reference's ``q0`` from ``initial_q``) follow the drawn values too.
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Annotated, Any

import numpy as np
from pydantic import BeforeValidator, Field

from stsmc_pin.config import SECTIONS, Experiment, _describe, read_toml, to_toml
from stsmc_pin.config.schema import current_keys, current_tables, validated
from stsmc_pin.errors import ConfigError
from stsmc_pin.fields import Count, Params, Positive, PositiveCount, fail

#: Distributions of ``[sweep.vary]``: random ones, then the grid.
RANDOM_KINDS = ("uniform", "loguniform", "normal", "choice")
DISTRIBUTIONS = (*RANDOM_KINDS, "grid")
#: Column of the per-run noise seed, when the sweep draws it (see :class:`Sweep`).
NOISE_SEED_KEY = "faults.noise_seed"
_NOISE_KEYS = ("faults.sigma_q", "faults.sigma_v")


def _is_number(x: object) -> bool:
    return isinstance(x, int | float) and not isinstance(x, bool) and math.isfinite(float(x))


def _dotted_keys(value: object) -> dict[str, Any]:
    if not isinstance(value, dict):
        fail(f"expected a table of dotted keys, got {_describe(value)}")
    return value


#: A table of dotted configuration keys to their distributions (checked against the experiment).
DottedKeys = Annotated[dict[str, Any], BeforeValidator(_dotted_keys)]


class SweepTable(Params):
    """The ``[sweep]`` table (its ``vary`` entries are checked against the experiment)."""

    samples: PositiveCount = Field(1, description="runs drawn (times the grid's points)")
    seed: Count = Field(0, description="seed of the draws")
    success_bound: Positive | None = Field(
        None, description="[rad] a completed run succeeds if its max |e| after 1 s is at most this"
    )
    vary: DottedKeys = Field(default_factory=dict, description="dotted key to its distribution")


@dataclass(frozen=True)
class Vary:
    """One entry of ``[sweep.vary]``.

    Attributes:
        key: Dotted configuration key, e.g. ``"plant.mass_scale"``.
        kind: One of :data:`DISTRIBUTIONS`.
        args: ``(lo, hi)``, ``(mean, sd)`` or the listed values.
        per_joint: Draw one value per joint (``width`` of them).
        width: Columns of the key in runs.csv: 0 for one column ``key``, n for
            ``key[0]`` ... ``key[n-1]``.
    """

    key: str
    kind: str
    args: tuple[Any, ...]
    per_joint: bool
    width: int

    @property
    def columns(self) -> list[str]:
        """The key's columns in runs.csv."""
        if self.width == 0:
            return [self.key]
        return [f"{self.key}[{j}]" for j in range(self.width)]

    def draw(self, rng: np.random.Generator) -> Any:
        """One random value (a number, a listed value, or a list per joint)."""
        n = self.width if self.per_joint else 0
        size = n if n else None
        if self.kind == "uniform":
            x = rng.uniform(self.args[0], self.args[1], size)
        elif self.kind == "loguniform":
            x = np.exp(rng.uniform(math.log(self.args[0]), math.log(self.args[1]), size))
        elif self.kind == "normal":
            x = rng.normal(self.args[0], self.args[1], size)
        else:  # choice
            index = rng.integers(len(self.args), size=size)
            if size is None:
                return self.args[int(index)]
            return [self.args[int(k)] for k in index]
        return [float(v) for v in x] if size else float(x)

    def cells(self, value: Any) -> list[Any]:
        """The key's runs.csv cells for ``value``."""
        if self.width == 0:
            return [value]
        if isinstance(value, list):
            return list(value)
        return [value] * self.width

    def check_points(self) -> list[Any]:
        """Values whose configuration is built before the first run."""
        if self.kind in ("uniform", "loguniform"):
            return list(dict.fromkeys(self.args))
        if self.kind == "normal":
            return [self.args[0]]
        return list(self.args)

    def to_dict(self) -> dict[str, Any]:
        """The ``[sweep.vary]`` entry, every default spelled out."""
        entry: dict[str, Any] = {self.kind: list(self.args)}
        if self.kind != "grid":
            entry["per_joint"] = self.per_joint
        return entry


def _lookup(config: Mapping[str, Any], key: str) -> tuple[bool, Any]:
    node: Any = config
    for part in key.split("."):
        if not isinstance(node, Mapping) or part not in node:
            return False, None
        node = node[part]
    return True, node


def set_key(tables: Mapping[str, Any], key: str, value: Any) -> dict[str, Any]:
    """A copy of the configuration tables with the dotted ``key`` set to ``value``.

    Only the tables on the way to the key are copied.
    """
    parts = key.split(".")
    out = dict(tables)
    node = out
    for part in parts[:-1]:
        child = node.get(part, {})
        child = dict(child) if isinstance(child, Mapping) else {}
        node[part] = child
        node = child
    node[parts[-1]] = value
    return out


def _parse_vary(key: object, spec: object, resolved: Mapping[str, Any], nv: int) -> Vary:
    name = f'sweep.vary."{key}"'
    key, spec, kind, per_joint = _vary_kind(name, key, spec)
    raw = spec[kind]
    where = f"{name}.{kind}"
    if not isinstance(raw, list):
        raise ConfigError(f"{where}: expected a list, got {_describe(raw)}")
    found, current = _lookup(resolved, key)
    joint_key = bool(
        found
        and isinstance(current, list)
        and len(current) == nv
        and all(_is_number(x) for x in current)
    )
    if kind in ("uniform", "loguniform", "normal"):
        args = value_range(where, kind, raw)
        width = nv if (joint_key and per_joint) else 0
        return Vary(key, kind, args, per_joint and joint_key, width)
    return _listed(key, where, kind, raw, per_joint and joint_key, nv)


def _vary_kind(name: str, key: object, spec: object) -> tuple[str, dict[str, Any], str, bool]:
    """One ``[sweep.vary]`` entry checked: its key, table, distribution and ``per_joint``."""
    key, spec, kind, per_joint = vary_entry(
        name, key, spec, DISTRIBUTIONS, per_joint=True, example=("plant.mass_scale", "uniform")
    )
    if kind == "grid" and "per_joint" in spec:
        raise ConfigError(f"{name}.per_joint: only for random draws, not with grid")
    return key, spec, kind, per_joint


def vary_entry(
    name: str,
    key: object,
    spec: object,
    kinds: Sequence[str],
    *,
    per_joint: bool,
    example: tuple[str, str],
) -> tuple[str, dict[str, Any], str, bool]:
    """One entry of a table of varied keys (``[sweep.vary]``, ``[tune.vary]``), checked.

    Args:
        name: The entry in messages (``'sweep.vary."plant.mass_scale"'``).
        key: The dotted configuration key.
        spec: Its table: one of ``kinds`` and, optionally, ``per_joint``.
        kinds: The distributions accepted.
        per_joint: ``per_joint``'s default.
        example: A key and a distribution, for the messages.

    Returns:
        The key, its table, its distribution and ``per_joint``.

    Raises:
        ConfigError: One line naming the entry.
    """
    if not isinstance(key, str) or "." not in key or key.split(".")[0] not in SECTIONS:
        raise ConfigError(
            f"{name}: expected a dotted configuration key whose first part is a table "
            f'({", ".join(SECTIONS)}), e.g. "{example[0]}"'
        )
    if not isinstance(spec, dict):
        raise ConfigError(
            f"{name}: expected a table with one of {', '.join(kinds)}, "
            f"e.g. {{ {example[1]} = [0.8, 1.2] }}, got {_describe(spec)}"
        )
    given = [k for k in spec if k in kinds]
    other = [k for k in spec if k not in kinds and k != "per_joint"]
    if other:
        raise ConfigError(f"{name}.{other[0]}: unknown; accepted: {', '.join(kinds)}, per_joint")
    if len(given) != 1:
        raise ConfigError(
            f"{name}: expected exactly one of {', '.join(kinds)}, got "
            f"{', '.join(given) if given else 'none'}"
        )
    flag = spec.get("per_joint", per_joint)
    if not isinstance(flag, bool):
        raise ConfigError(f"{name}.per_joint: expected true or false, got {_describe(flag)}")
    return key, spec, given[0], flag


def value_range(where: str, kind: str, raw: object, *, strict: bool = False) -> tuple[float, float]:
    """The two numbers of a uniform, log-uniform (``[lo, hi]``) or normal (``[mean, sd]``).

    Args:
        where: The entry in messages.
        kind: ``"uniform"``, ``"loguniform"`` or ``"normal"``.
        raw: The entry's list.
        strict: ``lo < hi`` rather than ``lo <= hi``.

    Raises:
        ConfigError: One line naming ``where``.
    """
    if not isinstance(raw, list) or len(raw) != 2 or not all(_is_number(x) for x in raw):
        what = "[mean, sd]" if kind == "normal" else "[lo, hi]"
        raise ConfigError(f"{where}: expected {what}, two finite numbers, got {raw!r}")
    a, b = float(raw[0]), float(raw[1])
    if kind == "normal":
        if b < 0.0:
            raise ConfigError(f"{where}: the standard deviation must be >= 0, got {b:g}")
        return a, b
    order = "<" if strict else "<="
    if b < a or (strict and b == a):
        raise ConfigError(f"{where}: expected lo {order} hi, got [{a:g}, {b:g}]")
    if kind == "loguniform" and a <= 0.0:
        raise ConfigError(f"{where}: expected 0 < lo {order} hi, got [{a:g}, {b:g}]")
    return a, b


def check_value(
    tables: Mapping[str, Any], base: Path, key: str, value: Any, where: str, shown: str
) -> None:
    """Build the configuration with ``key`` set to ``value``; a refusal names ``where``.

    Raises:
        ConfigError: ``'where."key": the value shown is refused: ...'``.
    """
    try:
        Experiment.from_dict(set_key(tables, key, value), base)
    except ConfigError as exc:
        raise ConfigError(f'{where}."{key}": the value {shown} is refused: {exc}') from None


def _listed(key: str, where: str, kind: str, raw: list[Any], per_joint: bool, nv: int) -> Vary:
    """A grid or choice: its values, whole vectors as one column per entry."""
    if not raw:
        raise ConfigError(f"{where}: expected at least one value")
    lengths = {len(v) for v in raw if isinstance(v, list)}
    if any(isinstance(v, dict) for v in raw):
        raise ConfigError(f"{where}: values must be numbers, strings, booleans or lists")
    if len(lengths) > 1:
        raise ConfigError(f"{where}: lists of different lengths {sorted(lengths)}")
    if lengths:  # whole vectors as values: one column per entry, drawn as a whole
        return Vary(key, kind, tuple(raw), False, lengths.pop())
    numeric = all(_is_number(v) for v in raw)
    if kind == "choice" and per_joint and numeric:
        return Vary(key, kind, tuple(raw), True, nv)
    return Vary(key, kind, tuple(raw), False, 0)


def _per_joint_probe(
    vary: Vary, spec: Mapping[str, Any], tables: Mapping[str, Any], base: Path, nv: int
) -> Vary:
    """``vary`` drawn per joint if its key takes one value per joint (a resolved scalar may)."""
    if vary.width or not spec.get("per_joint", True) or vary.kind == "grid" or nv == 1:
        return vary
    point = vary.check_points()[0]
    if not _is_number(point):
        return vary
    try:
        Experiment.from_dict(set_key(tables, vary.key, [point] * nv), base)
    except ConfigError:
        return vary
    return Vary(vary.key, vary.kind, vary.args, True, nv)


def _split_sweep_table(data: object) -> tuple[dict[str, Any], dict[str, Any]]:
    """A sweep file's experiment tables and its ``[sweep]`` table."""
    if not isinstance(data, Mapping):
        raise ConfigError(f"sweep file: expected tables, got {_describe(data)}")
    table = data.get("sweep")
    if not isinstance(table, dict):
        raise ConfigError(
            "sweep: a sweep file needs a [sweep] table (samples, seed, [sweep.vary])"
            if table is None
            else f"sweep: expected a table, got {_describe(table)}"
        )
    return current_tables({k: v for k, v in data.items() if k != "sweep"}), table


def _check_points(vary: Sequence[Vary], tables: Mapping[str, Any], base: Path) -> None:
    """Build the configuration at each check point of each varied key (the key named if refused)."""
    for v in vary:
        for point in v.check_points():
            check_value(tables, base, v.key, point, "sweep.vary", repr(point))


def _draws_noise_seed(
    vary: Sequence[Vary], experiment: Experiment, tables: Mapping[str, Any]
) -> bool:
    """Whether each run draws its own noise seed: noise is on and no seed is fixed."""
    keys = {v.key for v in vary}
    noisy = bool(keys & set(_NOISE_KEYS)) or any(
        any(experiment.config["faults"][k.split(".")[1]]) for k in _NOISE_KEYS
    )
    fixed_seed = NOISE_SEED_KEY in keys or "noise_seed" in tables.get("faults", {})
    return noisy and not fixed_seed


@dataclass(frozen=True)
class Sweep:
    """A validated sweep: the experiment tables, the varied keys and how run i is drawn.

    Build it with :meth:`from_toml` or :meth:`from_dict`. When the
    configuration has measurement noise (``faults.sigma_q`` or ``sigma_v``
    varied or non-zero) and fixes no ``faults.noise_seed``, every run draws
    its own noise seed (column ``faults.noise_seed``), so that the runs see
    independent noise.

    Attributes:
        tables: The experiment tables as given (no ``[sweep]``).
        base_dir: Folder that relative paths of ``tables`` resolve from.
        samples: Random draws per grid point.
        seed: Seed of the draws.
        vary: The varied keys, in file order.
        success_bound: A run succeeds when it completes and, if set, its
            largest ``|e|`` after ``t_steady`` is at most this [rad].
        nv: Joints of the robot.
        draw_noise_seed: Whether each run draws ``faults.noise_seed``.
        path: The sweep file, when read from one.
        cases: For a sweep of listed runs (:meth:`from_cases`), each run's
            values by dotted key; None for a sweep file.
    """

    tables: dict[str, Any]
    base_dir: Path
    samples: int
    seed: int
    vary: tuple[Vary, ...]
    success_bound: float | None
    nv: int
    draw_noise_seed: bool
    path: Path | None = None
    cases: tuple[dict[str, Any], ...] | None = None

    @classmethod
    def from_toml(cls, path: str | Path) -> Sweep:
        """Read and check a sweep file (relative paths resolve from its folder).

        Raises:
            ConfigError: The first bad key or value, named.
        """
        path = Path(path).resolve()
        sweep = cls.from_dict(read_toml(path), path.parent)
        return cls(**{**sweep.__dict__, "path": path})

    @classmethod
    def from_dict(cls, data: Mapping[str, Any], base_dir: str | Path | None = None) -> Sweep:
        """Check a parsed sweep file: every key, and the configuration at every listed value.

        The configuration is built with each grid and choice value, both ends
        of each uniform and log-uniform range and each normal mean (the
        other keys as given), so a value the configuration refuses fails
        here, before any run, with the key named.

        Raises:
            ConfigError: The first bad key or value, named.
        """
        base = Path.cwd() if base_dir is None else Path(base_dir)
        tables, table = _split_sweep_table(data)
        reader = validated(SweepTable, "sweep", table, None)
        samples, seed, bound = reader.samples, reader.seed, reader.success_bound
        vary_table = current_keys(reader.vary, "sweep.vary")
        experiment = Experiment.from_dict(tables, base)
        nv = experiment.robot.nv
        vary = tuple(
            _per_joint_probe(_parse_vary(k, v, experiment.config, nv), v, tables, base, nv)
            for k, v in vary_table.items()
        )
        _check_points(vary, tables, base)
        return cls(
            tables=tables,
            base_dir=base,
            samples=samples,
            seed=seed,
            vary=vary,
            success_bound=None if bound is None else float(bound),
            nv=nv,
            draw_noise_seed=_draws_noise_seed(vary, experiment, tables),
        )

    @classmethod
    def from_cases(
        cls,
        tables: Mapping[str, Any],
        cases: Sequence[Mapping[str, Any]],
        base_dir: str | Path | None = None,
        success_bound: float | None = None,
    ) -> Sweep:
        """A sweep of listed runs: run i is ``tables`` with ``cases[i]`` (dotted keys) set.

        Each run is built before the first one runs, so a bad case fails here.

        Raises:
            ConfigError: A case the configuration refuses (the run named).
        """
        base = Path.cwd() if base_dir is None else Path(base_dir)
        tables = current_tables(tables)
        nv = Experiment.from_dict(tables, base).robot.nv
        listed = tuple(current_keys(c, f"cases[{i}]") for i, c in enumerate(cases))
        for i, case in enumerate(listed):
            run_tables: dict[str, Any] = tables
            for key, value in case.items():
                run_tables = set_key(run_tables, key, value)
            try:
                Experiment.from_dict(run_tables, base)
            except ConfigError as exc:
                raise ConfigError(f"cases[{i}]: {exc}") from None
        return cls(tables, base, 1, 0, (), success_bound, nv, False, None, listed)

    @property
    def grid(self) -> tuple[Vary, ...]:
        """The grid keys, in file order."""
        return tuple(v for v in self.vary if v.kind == "grid")

    @property
    def grid_points(self) -> int:
        """Points of the cartesian product of the grids (1 without a grid)."""
        return math.prod(len(v.args) for v in self.grid)

    @property
    def n_runs(self) -> int:
        """Runs of the sweep: grid points x samples (or the listed cases)."""
        if self.cases is not None:
            return len(self.cases)
        return self.grid_points * self.samples

    @property
    def columns(self) -> list[str]:
        """The varied-value columns of runs.csv, in file order."""
        if self.cases is not None:
            return list(dict.fromkeys(k for c in self.cases for k in c))
        cols = [c for v in self.vary for c in v.columns]
        return [*cols, NOISE_SEED_KEY] if self.draw_noise_seed else cols

    def values(self, index: int) -> dict[str, Any]:
        """Run ``index``'s value of every varied key (and its noise seed if drawn).

        Raises:
            ConfigError: ``index`` outside ``[0, n_runs)``.
        """
        if not 0 <= index < self.n_runs:
            raise ConfigError(f"run: expected an index in [0, {self.n_runs}), got {index}")
        if self.cases is not None:
            return dict(self.cases[index])
        # Grid point index // samples in mixed radix, the first grid key slowest.
        p = index // self.samples
        by_key: dict[str, Any] = {}
        for v in reversed(self.grid):
            p, k = divmod(p, len(v.args))
            by_key[v.key] = v.args[k]
        rng = np.random.default_rng(np.random.SeedSequence(self.seed, spawn_key=(index,)))
        out: dict[str, Any] = {}
        for v in self.vary:
            out[v.key] = by_key[v.key] if v.kind == "grid" else v.draw(rng)
        if self.draw_noise_seed:
            out[NOISE_SEED_KEY] = int(rng.integers(2**31))
        return out

    def cells(self, values: Mapping[str, Any]) -> list[Any]:
        """The varied-value cells of a run's row, in :attr:`columns` order."""
        if self.cases is not None:
            return [values.get(c) for c in self.columns]
        cells = [c for v in self.vary for c in v.cells(values[v.key])]
        return [*cells, values[NOISE_SEED_KEY]] if self.draw_noise_seed else cells

    def run_tables(self, values: Mapping[str, Any]) -> dict[str, Any]:
        """The experiment tables of one run: :attr:`tables` with ``values`` set."""
        tables: dict[str, Any] = self.tables
        for key, value in values.items():
            tables = set_key(tables, key, value)
        return tables

    def to_dict(self) -> dict[str, Any]:
        """The ``[sweep]`` table, every default spelled out."""
        if self.cases is not None:
            raise ConfigError("sweep: a sweep of listed cases has no sweep file")
        table: dict[str, Any] = {"samples": self.samples, "seed": self.seed}
        if self.success_bound is not None:
            table["success_bound"] = self.success_bound
        table["vary"] = {v.key: v.to_dict() for v in self.vary}
        return table

    def to_toml(self) -> str:
        """The sweep file, resolved: every ``[sweep]`` default spelled out, paths absolute.

        The experiment tables are kept as given (so defaults that follow a
        varied key keep following it), with ``robot.urdf`` and
        ``robot.package_dirs`` made absolute.
        """
        tables = {k: dict(v) if isinstance(v, Mapping) else v for k, v in self.tables.items()}
        robot = tables.get("robot")
        if isinstance(robot, dict):
            if isinstance(robot.get("urdf"), str):
                robot["urdf"] = str((self.base_dir / Path(robot["urdf"]).expanduser()).resolve())
            if isinstance(robot.get("package_dirs"), list):
                robot["package_dirs"] = [
                    str((self.base_dir / Path(d).expanduser()).resolve())
                    for d in robot["package_dirs"]
                    if isinstance(d, str)
                ]
        origin = f" Resolved from {self.path}." if self.path else ""
        header = (
            f"stsmc-pin sweep: {self.n_runs} runs.{origin}\n"
            "Each run is these tables with its drawn values set (see runs.csv)."
        )
        return to_toml({**tables, "sweep": self.to_dict()}, header=header)


def sweep_columns(sweep: Sweep, metrics: Sequence[str]) -> list[str]:
    """Every column of runs.csv: ``run``, the varied values, ``status``, ``metrics``, ``message``, ``wall_s``."""
    return ["run", *sweep.columns, "status", *metrics, "message", "wall_s"]
