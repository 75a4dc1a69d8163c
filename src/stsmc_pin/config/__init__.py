"""Experiment configurations in TOML: one file describes a whole run.

A configuration has seven tables, every key optional::

    [robot]        urdf = "arm.urdf" (or .xacro) | mjcf = "arm.xml" | example = "ur5";
                   xacro_args; locked_joints; package_dirs; gravity
    [plant]        mass_scale, damping, friction, armature, friction_velocity (the simulated plant)
    [reference]    kind (a kind of stsmc_pin.reference.REFERENCES) and its keys
    [controller]   kind (of stsmc_pin.control.CONTROLLERS), preset, model_friction and its keys
    [disturbance]  kind (of stsmc_pin.disturbance.DISTURBANCES) and its keys
    [simulation]   duration, rate, plant_tolerance | substeps, initial_q, initial_v,
                   torque_limit, v_max
    [faults]       the keys of the fault kinds (stsmc_pin.faults.FAULTS)

docs/configuration.md lists every key (its tables are generated from the
schema). An empty file is the paper's case; a file naming only a robot
tracks a 0.3 rad, 0.5 Hz sine about home with the BF-STA and the "paper"
preset. Relative paths resolve from the configuration file's folder.

The package is split by job:

- :mod:`stsmc_pin.config.schema`: the tables' models (validation, defaults,
  JSON Schema, the docs' key tables) and TOML reading and writing;
- :mod:`stsmc_pin.config.experiment`: :class:`Experiment`, built from a
  configuration, run and written (:func:`run_experiment`);
- :mod:`stsmc_pin.config.paper`: the paper's 2-link case.
"""

from stsmc_pin.config.experiment import (
    LIMIT_TOLERANCE,
    Experiment,
    RunOutputs,
    output_bytes,
    run_experiment,
    write_experiment,
)
from stsmc_pin.config.paper import (
    PAPER_CASE_V_MAX,
    is_paper_case,
    paper_case_config,
    run_paper_case,
)
from stsmc_pin.config.schema import (
    DEFAULT_DURATION,
    DEFAULT_PLANT_TOLERANCE,
    DEFAULT_RATE,
    MAX_NESTING,
    MAX_PLANT_STEPS,
    MAX_SAMPLES,
    MAX_SUBSTEPS,
    MIN_PLANT_TOLERANCE,
    SECTIONS,
    json_schema,
    key_tables,
    read_toml,
    to_toml,
    tomllib,
)
from stsmc_pin.errors import ConfigError
from stsmc_pin.faults import DEFAULT_NOISE_SEED
from stsmc_pin.fields import describe as _describe
from stsmc_pin.reference import DEFAULT_AMPLITUDE as DEFAULT_SINE_AMPLITUDE

#: Default sine frequency [Hz] of ``[reference] kind = "sine"``.
DEFAULT_SINE_FREQUENCY = 0.5

__all__ = [
    "DEFAULT_DURATION",
    "DEFAULT_NOISE_SEED",
    "DEFAULT_PLANT_TOLERANCE",
    "DEFAULT_RATE",
    "DEFAULT_SINE_AMPLITUDE",
    "DEFAULT_SINE_FREQUENCY",
    "LIMIT_TOLERANCE",
    "MAX_NESTING",
    "MAX_PLANT_STEPS",
    "MAX_SAMPLES",
    "MAX_SUBSTEPS",
    "MIN_PLANT_TOLERANCE",
    "PAPER_CASE_V_MAX",
    "SECTIONS",
    "ConfigError",
    "Experiment",
    "RunOutputs",
    "_describe",
    "is_paper_case",
    "json_schema",
    "key_tables",
    "output_bytes",
    "paper_case_config",
    "read_toml",
    "run_experiment",
    "run_paper_case",
    "to_toml",
    "tomllib",
    "write_experiment",
]
