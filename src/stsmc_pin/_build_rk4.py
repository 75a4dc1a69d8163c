"""Build the optional compiled RK4 plant step, ``stsmc_pin._rk4``.

Usage: ``python -m stsmc_pin._build_rk4`` (after ``pip install cmeel-eigen``).

:mod:`stsmc_pin.simulate` integrates the plant with ``_rk4`` when it is
importable and with its Python RK4 (ABA called from Python) otherwise; both
give the same trajectory (tested to 1e-12). The extension is compiled with the system C++
compiler against what PyPI wheels ship: Pinocchio's headers and
``libpinocchio_default`` from the ``pin`` wheel, Boost from ``cmeel-boost``
(a dependency of ``pin``) and Eigen's headers from ``cmeel-eigen``. It calls
Pinocchio's precompiled ABA, the very function ``pinocchio.aba`` calls, on
the caller's model passed as ``pin.Model.saveToString()``.
"""

from __future__ import annotations

import os
import shlex
import subprocess
import sys
import sysconfig
import time
from pathlib import Path

import pinocchio

from stsmc_pin.errors import StsmcError

# Pinocchio's CMake config sets these for every user of its headers.
_DEFINES = (
    "BOOST_MPL_LIMIT_LIST_SIZE=30",
    "BOOST_MPL_LIMIT_VECTOR_SIZE=30",
    "BOOST_MPL_CFG_NO_PREPROCESSED_HEADERS",
    "BOOST_FUSION_INVOKE_MAX_ARITY=12",
    "PINOCCHIO_ENABLE_TEMPLATE_INSTANTIATION",
    "NDEBUG",
)


def cmeel_prefix() -> Path:
    """The ``cmeel.prefix`` folder of the installed ``pin`` wheel (headers and libraries)."""
    # .../cmeel.prefix/lib/python3.X/site-packages/pinocchio/__init__.py
    return Path(pinocchio.__file__).resolve().parents[4]


def extension_path() -> Path:
    """Where the built extension goes: next to this module, importable as ``stsmc_pin._rk4``."""
    return Path(__file__).with_name("_rk4" + str(sysconfig.get_config_var("EXT_SUFFIX")))


def build_command(prefix: Path, output: Path) -> list[str]:
    """The compiler command line for ``_rk4.cpp``."""
    source = Path(__file__).with_name("_rk4.cpp")
    cxx = shlex.split(os.environ.get("CXX", "c++"))
    return [
        *cxx,
        "-O2",
        "-shared",
        "-fPIC",
        "-std=c++17",
        "-w",
        *(f"-D{d}" for d in _DEFINES),
        f'-DSTSMC_PINOCCHIO_VERSION="{pinocchio.__version__}"',
        f"-I{sysconfig.get_paths()['include']}",
        f"-I{prefix / 'include'}",
        f"-I{prefix / 'include' / 'eigen3'}",
        str(source),
        "-o",
        str(output),
        f"-L{prefix / 'lib'}",
        "-lpinocchio_default",
        "-lboost_serialization",
        f"-Wl,-rpath,{prefix / 'lib'}",
    ]


def build() -> Path:
    """Compile the extension; return its path.

    Raises:
        StsmcError: Eigen's headers are missing (``pip install cmeel-eigen``)
            or the compiler failed (its output is in the message).
    """
    prefix = cmeel_prefix()
    if not (prefix / "include" / "eigen3" / "Eigen" / "Core").is_file():
        raise StsmcError(
            f"Eigen headers not found under {prefix / 'include' / 'eigen3'}: "
            "run `pip install cmeel-eigen` first"
        )
    output = extension_path()
    tmp = output.with_suffix(".tmp.so")
    done = subprocess.run(build_command(prefix, tmp), capture_output=True, text=True)
    if done.returncode != 0:
        tmp.unlink(missing_ok=True)
        raise StsmcError(f"building {output.name} failed:\n{done.stderr[-4000:]}")
    os.replace(tmp, output)  # never leave a half-written extension behind
    return output


def main() -> None:
    """Build and report where the extension went and how long it took."""
    start = time.perf_counter()
    try:
        path = build()
    except StsmcError as exc:
        print(f"error: {exc}", file=sys.stderr)
        raise SystemExit(1) from None
    print(f"built {path} in {time.perf_counter() - start:.0f} s")


if __name__ == "__main__":
    main()
