"""Mutation run over the control law, the gain schedule and the plant step.

Each mutant is one small change (an operator, a comparison, a constant, a
call) at one place of one target function; a fast subset of the suite then
runs against it, stopping at the first failure. A mutant the subset fails on
is *killed*; one it passes is a *survivor*, to be killed by a new test or
explained (docs/developers/mutation.md).

By default the mutants run as plain Python (``NUMBA_DISABLE_JIT=1``: the
same source, no compilation), all in one process: each mutant swaps the code
of its function, then pytest runs in that process. With ``--compiled`` each
mutant runs compiled, in a fresh process on a scratch copy of the package,
all sharing one Numba cache folder: the package keys its cache on the
source of every called module, so only what a mutant changes is recompiled.

    python tools/mutate.py                        # every mutant, report on stdout
    python tools/mutate.py --list                 # the mutants, not run
    python tools/mutate.py --only control/gains.py:barrier_gains_joint --json out.json
    python tools/mutate.py --only integrators.py --shard 2/2   # half of them (run 1/2 too)
    python tools/mutate.py --only integrators.py --match "integrators.py:207 " ":484 "

Measurements go to docs/developers/mutation.md, with the command that printed them.
"""

from __future__ import annotations
import __future__

import argparse
import ast
import contextlib
import importlib
import io
import json
import os
import shutil
import signal
import subprocess
import sys
import tempfile
import time
import types
from dataclasses import asdict, dataclass
from pathlib import Path
from typing import Any

ROOT = Path(__file__).resolve().parents[1]
PACKAGE = ROOT / "src" / "stsmc_pin"

#: (file under src/stsmc_pin, function): the control law, the gain schedule, the plant step.
TARGETS = (
    ("control/surface.py", "terminal_terms"),
    ("control/surface.py", "nonsingular_terms"),
    ("control/surface.py", "command"),
    ("control/gains.py", "barrier_gains_joint"),
    ("control/sta.py", "explicit_sta"),
    ("control/sta.py", "implicit_sta"),
    ("control/bfsta.py", "_history"),
    ("control/bfsta.py", "_joint_gains"),
    ("control/bfsta.py", "_limit_torque"),
    ("control/bfsta.py", "_sliding_sta_step"),
    ("control/base.py", "computed_torque"),
    ("control/limits.py", "exceeds"),
    ("control/limits.py", "clip_torque"),
    ("control/limits.py", "solve_spd"),
    ("control/limits.py", "scale_into_limits"),
    ("control/limits.py", "condition"),
    ("plant.py", "joint_loss"),
    ("plant.py", "_net_torque"),
    ("plant.py", "forward_dynamics"),
    ("integrators.py", "_store"),
    ("integrators.py", "_form"),
    ("integrators.py", "_next_stage"),
    ("integrators.py", "_stage"),
    ("integrators.py", "_accept"),
    ("integrators.py", "RungeKutta._make_stages"),
    ("integrators.py", "FixedStepRK._restart"),
    ("integrators.py", "FixedStepRK._single_step"),
    ("integrators.py", "FixedStepRK._substep_period"),
    ("integrators.py", "AdaptiveRK.period"),
)

#: The fast subset: the law against the plain implementation, the barrier in
#: closed loop, the saturation law, the gain and STA unit tests, the plant
#: against its oracles.
SUBSET = (
    "tests/test_law_independent.py",
    "tests/test_limits_independent.py",
    "tests/test_control_limits.py::test_no_active_limit_gives_bit_identical_torques",
    "tests/test_control_limits.py::test_saturated_step_is_feasible_scaled_and_its_rate_is_what_the_model_gives",
    "tests/test_control_limits.py::test_ct_pd_clips",
    "tests/test_control_limits.py::test_no_windup_while_saturated",
    "tests/test_control_gains.py",
    "tests/test_control_sta.py",
    "tests/test_barrier_closed_loop.py",
    "tests/test_simulate.py::test_controller_sampled_on_the_grid_and_torque_held",
    "tests/test_simulate.py::test_rk4_is_fourth_order",
    "tests/test_simulate.py::test_disturbance_at_every_rk4_stage",
    "tests/test_simulate.py::test_divergence_keeps_partial_result_with_time_and_state",
    "tests/test_divergence_bound.py",
    "tests/test_fast_loop.py",
    "tests/test_integrators.py::test_adaptive_plant_equals_solve_ivp_on_the_closed_form",
    "tests/test_integrators.py::test_tolerance_honoured_on_a_stiff_case",
    "tests/test_integrators.py::test_adaptive_steps_are_those_of_a_plain_embedded_pair",
    "tests/test_integrators.py::test_a_step_ending_on_the_sample_unshortened_passes_on_its_own_proposal",
    "tests/test_integrators.py::test_a_plant_at_rest_takes_one_step_a_period",
    "tests/test_integrators.py::test_fixed_rk4_counts_four_aba_calls_per_step",
    "tests/test_integrators.py::test_adaptive_counts_its_aba_calls",
    "tests/test_integrators.py::test_step_shortened_to_end_on_the_sample",
    "tests/test_integrators.py::test_a_period_stops_at_the_step_cap",
    "tests/test_integrators.py::test_a_step_of_the_minimum_length_is_accepted_whatever_its_error",
    "tests/test_integrators.py::test_a_run_that_cannot_meet_its_tolerance_stops_with_time_and_state",
    "tests/test_integrators.py::test_non_finite_torque_leaves_the_state",
    "tests/test_integrators.py::test_an_infinite_torque_is_reported_not_integrated",
    "tests/test_integrators.py::test_a_non_finite_acceleration_from_a_finite_torque_is_divergence",
    "tests/test_plant.py::test_forward_dynamics_matches_the_closed_form",
    "tests/test_plant.py::test_each_effect_alone",
    "tests/test_plant.py::test_simulated_run_matches_the_closed_form",
    "tests/test_plant.py::test_friction_velocity_scale",
    "tests/test_plant.py::test_a_rigid_plant_is_unchanged",
)

#: The tests run first for a mutant of each file (most mutants die in the first few).
FIRST = {
    "simulate.py": ("tests/test_simulate", "tests/test_fast", "tests/test_div", "tests/test_int"),
    "integrators.py": (
        "tests/test_int",
        "tests/test_fast",
        "tests/test_div",
        "tests/test_simulate",
    ),
    "plant.py": ("tests/test_plant", "tests/test_int", "tests/test_fast"),
    "control/limits.py": ("tests/test_limits_independent", "tests/test_control_limits"),
    "control/gains.py": ("tests/test_control_gains", "tests/test_law_independent"),
    "control/sta.py": ("tests/test_control_sta", "tests/test_law_independent"),
}


def _ordered(file: str) -> list[str]:
    """:data:`SUBSET` with the tests of ``file`` first (:data:`FIRST`), in their order."""
    first = FIRST.get(file, ())

    def rank(test: str) -> int:
        return next((i for i, prefix in enumerate(first) if test.startswith(prefix)), len(first))

    return sorted(SUBSET, key=rank)


_BINOP_SWAPS: dict[type[ast.operator], type[ast.operator]] = {
    ast.Add: ast.Sub,
    ast.Sub: ast.Add,
    ast.Mult: ast.Div,
    ast.Div: ast.Mult,
    ast.Pow: ast.Mult,
}
_CMP_SWAPS: dict[type[ast.cmpop], type[ast.cmpop]] = {
    ast.Lt: ast.LtE,
    ast.LtE: ast.Lt,
    ast.Gt: ast.GtE,
    ast.GtE: ast.Gt,
    ast.Eq: ast.NotEq,
    ast.NotEq: ast.Eq,
}
_CALL_SWAPS = {"fmin": "fmax", "fmax": "fmin", "sign": "abs"}

#: Mutants named in issue 21, run against the closed-loop tests alone (every
#: failing test listed): (file, function, change, text, replacement).
NAMED = (
    (
        "control/gains.py",
        "barrier_gains_joint",
        "k2 = b instead of eps b / (eps - |s|)",
        "k2 = (eps2 * g2.b[j]) / (eps2 - fmin(abs_s, margin * eps2))",
        "k2 = g2.b[j]",
    ),
    (
        "control/gains.py",
        "barrier_gains_joint",
        "eps + |s| for eps - |s| in k1",
        "k1 = (eps1 * g1.b[j]) / (eps1 - fmin(abs_s, margin * eps1))",
        "k1 = (eps1 * g1.b[j]) / (eps1 + fmin(abs_s, margin * eps1))",
    ),
)
CLOSED_LOOP = ("tests/test_barrier_closed_loop.py",)


@dataclass
class Mutant:
    """One change at one place: ``file:line:col``, what it does, and what the subset said."""

    file: str
    function: str
    line: int
    col: int
    change: str
    status: str = "not run"
    killed_by: str = ""
    seconds: float = 0.0
    named: bool = False


def _find_def(tree: ast.Module, function: str) -> ast.FunctionDef | None:
    """The top-level ``def function``, or ``def method`` of ``class Class`` for ``"Class.method"``."""
    body: list[ast.stmt] = tree.body
    *owner, name = function.split(".")
    if owner:
        cls = next((n for n in body if isinstance(n, ast.ClassDef) and n.name == owner[0]), None)
        body = cls.body if cls is not None else []
    return next((n for n in body if isinstance(n, ast.FunctionDef) and n.name == name), None)


def _sites(tree: ast.AST, file: str, function: str) -> list[tuple[Mutant, ast.AST, str]]:
    """Every mutation site of ``function`` in ``tree``: (mutant, node, how)."""
    fn = _find_def(tree, function)
    if fn is None:
        raise SystemExit(f"{file}: no function {function} (update TARGETS)")
    body = [n for stmt in fn.body for n in ast.walk(stmt)]
    if body and isinstance(fn.body[0], ast.Expr) and isinstance(fn.body[0].value, ast.Constant):
        skip = {id(n) for n in ast.walk(fn.body[0])}  # the docstring
        body = [n for n in body if id(n) not in skip]
    # Index arithmetic (``stages[i, nv + k]``, ``ints[nv + 4]``) is not mutated: an
    # off-by-one there reads another row or out of bounds, which any test sees.
    index = {id(n) for s in ast.walk(fn) if isinstance(s, ast.Subscript) for n in ast.walk(s.slice)}
    body = [n for n in body if id(n) not in index]
    out: list[tuple[Mutant, ast.AST, str]] = []

    def add(node: ast.AST, change: str, how: str) -> None:
        m = Mutant(file, function, node.lineno, node.col_offset, change)  # type: ignore[attr-defined]
        out.append((m, node, how))

    for node in body:
        if isinstance(node, ast.BinOp) and type(node.op) in _BINOP_SWAPS:
            new = _BINOP_SWAPS[type(node.op)]
            add(node, f"{type(node.op).__name__} -> {new.__name__}: {ast.unparse(node)}", "binop")
        elif isinstance(node, ast.AugAssign) and type(node.op) in _BINOP_SWAPS:
            new = _BINOP_SWAPS[type(node.op)]
            add(node, f"{type(node.op).__name__}= -> {new.__name__}=: {ast.unparse(node)}", "aug")
        elif (
            isinstance(node, ast.Compare) and len(node.ops) == 1 and type(node.ops[0]) in _CMP_SWAPS
        ):
            new = _CMP_SWAPS[type(node.ops[0])]
            add(node, f"{type(node.ops[0]).__name__} -> {new.__name__}: {ast.unparse(node)}", "cmp")
        elif isinstance(node, ast.BoolOp):
            add(node, f"{type(node.op).__name__} swapped: {ast.unparse(node)}", "boolop")
        elif isinstance(node, ast.UnaryOp) and isinstance(node.op, ast.USub):
            add(node, f"unary minus dropped: {ast.unparse(node)}", "neg")
        elif (
            isinstance(node, ast.Constant)
            and isinstance(node.value, float)
            and not isinstance(node.value, bool)
        ):
            add(node, f"constant {node.value!r} -> {node.value * 1.5 + 0.5!r}", "const")
        elif (
            isinstance(node, ast.Call)
            and isinstance(node.func, ast.Name)
            and node.func.id in _CALL_SWAPS
        ):
            add(node, f"{node.func.id} -> {_CALL_SWAPS[node.func.id]}: {ast.unparse(node)}", "call")
    return out


def _apply(node: ast.AST, how: str) -> ast.AST:
    """Mutate ``node`` in place (or return the node that replaces it)."""
    if how in ("binop", "aug"):
        node.op = _BINOP_SWAPS[type(node.op)]()  # type: ignore[attr-defined]
    elif how == "cmp":
        node.ops = [_CMP_SWAPS[type(node.ops[0])]()]  # type: ignore[attr-defined]
    elif how == "boolop":
        node.op = ast.Or() if isinstance(node.op, ast.And) else ast.And()  # type: ignore[attr-defined]
    elif how == "neg":
        return node.operand  # type: ignore[attr-defined,no-any-return]
    elif how == "const":
        node.value = node.value * 1.5 + 0.5  # type: ignore[attr-defined]
    elif how == "call":
        node.func.id = _CALL_SWAPS[node.func.id]  # type: ignore[attr-defined]
    return node


class _Replace(ast.NodeTransformer):
    def __init__(self, target: ast.AST, how: str) -> None:
        self.target, self.how = target, how

    def generic_visit(self, node: ast.AST) -> ast.AST:
        node = super().generic_visit(node)
        return _apply(node, self.how) if node is self.target else node


def mutants(only: list[str]) -> list[tuple[Mutant, str]]:
    """Every mutant of the targets, with the mutated source of its file."""
    out = []
    for file, function in TARGETS:
        if only and f"{file}:{function}" not in only and file not in only:
            continue
        source = (PACKAGE / file).read_text(encoding="utf-8")
        for i, (m, _, how) in enumerate(_sites(ast.parse(source), file, function)):
            tree = ast.parse(source)  # a fresh tree per mutant: find the same site again
            node = _sites(tree, file, function)[i][1]
            mutated = ast.unparse(ast.fix_missing_locations(_Replace(node, how).visit(tree)))
            out.append((m, mutated))
    return out


def named_mutants() -> list[tuple[Mutant, str]]:
    """The mutants of :data:`NAMED`, with the mutated source of their file."""
    out = []
    for file, function, change, text, replacement in NAMED:
        source = (PACKAGE / file).read_text(encoding="utf-8")
        if source.count(text) != 1:
            raise SystemExit(f"{file}: the text of the named mutant '{change}' moved: update NAMED")
        line = source[: source.index(text)].count("\n") + 1
        m = Mutant(file, function, line, 0, change, named=True)
        out.append((m, source.replace(text, replacement)))
    return out


def _failures(output: str) -> str:
    found = [
        line.split(" ", 1)[1].split(" - ")[0]
        for line in output.splitlines()
        if line.startswith(("FAILED ", "ERROR "))
    ]
    return ", ".join(found) if found else "(no FAILED line: see the run)"


class _Failures:
    """A pytest plugin: the failed tests (and collections), the passed count, each test's time."""

    def __init__(self) -> None:
        self.ids: list[str] = []
        self.passed = 0
        #: Setup, call and teardown [s] of each test, by node id.
        self.seconds: dict[str, float] = {}

    def pytest_runtest_logreport(self, report: Any) -> None:
        self.seconds[report.nodeid] = self.seconds.get(report.nodeid, 0.0) + report.duration
        if report.failed:
            self.ids.append(str(report.nodeid))
        elif report.when == "call" and report.passed:
            self.passed += 1

    def pytest_collectreport(self, report: Any) -> None:
        if report.failed:
            self.ids.append(str(report.nodeid))


class _MutantTimeoutError(Exception):
    """Raised in the running test when it takes longer than its budget."""


class _Budget:
    """A pytest plugin that stops a test running far longer than on the unmutated package.

    A test's budget is ``factor`` times its time on the unmutated package,
    plus the longest test of its file there (a module fixture may be built in
    another test of the file when the order changes), plus ``slack`` [s]:
    a mutant that makes a step loop (every adaptive step rejected, say) is
    stopped there and counted killed, saying so; a slow survivor is not.
    """

    def __init__(self, base: dict[str, float], factor: float, slack: float) -> None:
        self.factor, self.slack, self.base = factor, slack, base
        self.longest: dict[str, float] = {}
        for nodeid, seconds in base.items():
            file = nodeid.split("::")[0]
            self.longest[file] = max(self.longest.get(file, 0.0), seconds)
        #: The tests stopped, with their budget [s].
        self.stopped: list[str] = []
        self._running = ""

    def budget(self, nodeid: str) -> float:
        """The budget [s] of the test ``nodeid``."""
        longest = self.longest.get(nodeid.split("::")[0], max(self.base.values(), default=0.0))
        return self.factor * (self.base.get(nodeid, longest) + longest) + self.slack

    def ring(self, signum: int, frame: object) -> None:
        """The SIGALRM handler: note the test, raise in it."""
        self.stopped.append(f"{self._running} (budget {self.budget(self._running):.0f} s)")
        signal.setitimer(signal.ITIMER_REAL, 5.0)  # again, should the test swallow it
        raise _MutantTimeoutError(f"over its budget of {self.budget(self._running):.0f} s")

    def pytest_runtest_logstart(self, nodeid: str, location: object) -> None:
        self._running = nodeid
        signal.setitimer(signal.ITIMER_REAL, self.budget(nodeid))

    def pytest_runtest_logfinish(self, nodeid: str, location: object) -> None:
        signal.setitimer(signal.ITIMER_REAL, 0.0)


def _pytest(args: list[str], budget: _Budget | None = None) -> tuple[list[str], dict[str, float]]:
    """Run pytest in this process, quietly: the failed node ids (empty: all passed), the times.

    Raises:
        SystemExit: pytest did not run the tests (usage or internal error,
            nothing collected): the run would mean nothing.
    """
    import pytest

    failures = _Failures()
    plugins: list[object] = [failures] if budget is None else [failures, budget]
    with contextlib.redirect_stdout(io.StringIO()), contextlib.redirect_stderr(io.StringIO()):
        code = pytest.main(["-q", "-p", "no:cacheprovider", *args], plugins=plugins)
    if code == 0 and failures.passed and not failures.ids:
        return [], failures.seconds
    if code == 1 and failures.ids:
        return failures.ids, failures.seconds
    raise SystemExit(f"pytest {' '.join(args)} exited {code} ({failures.passed} passed): stopped")


def _mutated_code(m: Mutant, mutated: str, module: types.ModuleType) -> types.CodeType:
    """The code object of ``m.function`` as the mutated source of its file defines it."""
    fdef = _find_def(ast.parse(mutated), m.function)
    assert fdef is not None
    fdef.decorator_list = []  # the code only: no compilation
    *owner, name = m.function.split(".")
    # A method is compiled inside a class of its name, so that super() finds its cell.
    body: ast.stmt = ast.ClassDef(owner[0], [], [], [fdef], [], type_params=[]) if owner else fdef
    namespace = dict(vars(module))
    flags = __future__.annotations.compiler_flag
    tree = ast.fix_missing_locations(ast.Module([body], []))
    exec(compile(tree, str(module.__file__), "exec", flags=flags), namespace)
    fn = vars(namespace[owner[0]])[name] if owner else namespace[name]
    return fn.__code__  # type: ignore[no-any-return]


def _function(module: types.ModuleType, function: str) -> Any:
    """The function object of ``function`` (``"Class.method"`` for a method) in ``module``."""
    *owner, name = function.split(".")
    return vars(getattr(module, owner[0]))[name] if owner else getattr(module, name)


def run_in_process(selected: list[tuple[Mutant, str]], factor: float, slack: float) -> None:
    """Each mutant as plain Python in this process: its function's code swapped, pytest run.

    With ``NUMBA_DISABLE_JIT=1`` every compiled function is the plain Python
    function, called through the same object from every module, so swapping
    its ``__code__`` mutates every caller; nothing is re-imported or compiled.
    A test that runs far longer than on the unmutated package (:class:`_Budget`:
    an adaptive step that never ends, say) is stopped and the mutant counted
    killed, saying so.
    """
    assert os.environ.get("NUMBA_DISABLE_JIT") == "1"
    import stsmc_pin

    if not Path(stsmc_pin.__file__).resolve().is_relative_to(PACKAGE):
        raise SystemExit(
            f"stsmc_pin comes from {stsmc_pin.__file__}: set PYTHONPATH={ROOT / 'src'}"
        )
    os.chdir(ROOT)
    t0 = time.perf_counter()
    failed, seconds = _pytest(["-x", *SUBSET])
    if failed:
        raise SystemExit(f"the subset fails on the unmutated package: {failed}")
    print(f"the subset on the unmutated package: {time.perf_counter() - t0:.0f} s", flush=True)
    previous = signal.getsignal(signal.SIGALRM)
    for m, mutated in selected:
        module = importlib.import_module("stsmc_pin." + m.file[:-3].replace("/", "."))
        fn = _function(module, m.function)
        original = fn.__code__
        budget = _Budget(seconds, factor, slack)
        t0 = time.perf_counter()
        fn.__code__ = _mutated_code(m, mutated, module)
        signal.signal(signal.SIGALRM, budget.ring)
        try:  # do not edit the tree meanwhile: pytest reads the test files from it
            if m.named:  # every closed-loop test, not only the first that fails
                failed, _ = _pytest(list(CLOSED_LOOP), budget)
            else:  # the tests of the mutated part first: most mutants die in seconds
                failed, _ = _pytest(["-x", *_ordered(m.file)], budget)
        except (_MutantTimeoutError, SystemExit):  # the alarm outside a test: pytest stopped
            if not budget.stopped:
                raise
        finally:
            signal.setitimer(signal.ITIMER_REAL, 0.0)
            signal.signal(signal.SIGALRM, previous)
            fn.__code__ = original
        if budget.stopped:
            failed = [f"stopped: {', '.join(budget.stopped)}"]
        m.status, m.killed_by = ("killed", ", ".join(failed)) if failed else ("survived", "")
        m.seconds = time.perf_counter() - t0
        print(
            f"{m.status:8} {m.file}:{m.line} {m.function}: {m.change}  [{m.killed_by}] "
            f"{m.seconds:.0f} s",
            flush=True,
        )


def run(selected: list[tuple[Mutant, str]], timeout: float, compiled: bool) -> None:
    scratch = Path(tempfile.mkdtemp(prefix="stsmc-mutants-"))
    src = scratch / "src"
    shutil.copytree(
        PACKAGE, src / "stsmc_pin", ignore=shutil.ignore_patterns("__pycache__", "*.so")
    )
    env = {k: v for k, v in os.environ.items() if not k.startswith("NUMBA_")}
    env.update(PYTHONPATH=str(src), NUMBA_CACHE_DIR=str(scratch / "numba-cache"), MPLBACKEND="Agg")
    if not compiled:  # the same source run as plain Python: no compilation per mutant
        env["NUMBA_DISABLE_JIT"] = "1"
    cmd = [sys.executable, "-m", "pytest", "-x", "-q", "-p", "no:cacheprovider"]
    base = subprocess.run(
        [*cmd, *SUBSET], cwd=ROOT, env=env, capture_output=True, text=True, timeout=timeout
    )
    if base.returncode != 0:
        raise SystemExit(f"the subset fails on the unmutated package:\n{base.stdout[-3000:]}")
    for m, mutated in selected:
        path = src / "stsmc_pin" / m.file
        original = path.read_text(encoding="utf-8")
        path.write_text(mutated, encoding="utf-8")
        t0 = time.perf_counter()
        try:
            if m.named:  # every closed-loop test, not only the first that fails
                args = [a for a in cmd if a != "-x"] + list(CLOSED_LOOP)
            else:  # the tests of the mutated part first: most mutants die in seconds
                args = cmd + _ordered(m.file)
            done = subprocess.run(
                args, cwd=ROOT, env=env, capture_output=True, text=True, timeout=timeout
            )
            m.status = "survived" if done.returncode == 0 else "killed"
            if done.returncode != 0:
                m.killed_by = _failures(done.stdout)
        except subprocess.TimeoutExpired:
            m.status, m.killed_by = "killed", f"timeout after {timeout:g} s"
        finally:
            path.write_text(original, encoding="utf-8")
        m.seconds = time.perf_counter() - t0
        print(
            f"{m.status:8} {m.file}:{m.line} {m.function}: {m.change}  [{m.killed_by}]", flush=True
        )
    shutil.rmtree(scratch, ignore_errors=True)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--only", nargs="*", default=[], help="file or file:function to mutate")
    parser.add_argument("--list", action="store_true", help="list the mutants without running")
    parser.add_argument(
        "--match", nargs="*", default=[], help="only the mutants whose listed line has one of these"
    )
    parser.add_argument("--json", type=Path, help="write the results here")
    parser.add_argument(
        "--timeout", type=float, default=1800.0, help="per mutant with --compiled [s]"
    )
    parser.add_argument(
        "--factor",
        type=float,
        default=5.0,
        help="a test is stopped after this many times its unmutated time (plain Python)",
    )
    parser.add_argument("--slack", type=float, default=60.0, help="plus this [s] (plain Python)")
    parser.add_argument(
        "--shard",
        default="1/1",
        help="K/N: run every N-th mutant from the K-th (the named ones in shard 1), for N processes",
    )
    parser.add_argument(
        "--compiled", action="store_true", help="run the mutants compiled (default: plain Python)"
    )
    args = parser.parse_args()
    k, n = (int(part) for part in args.shard.split("/"))
    if not 1 <= k <= n:
        parser.error(f"--shard: expected K/N with 1 <= K <= N, got {args.shard!r}")
    chosen = [
        (m, text)
        for m, text in mutants(args.only)
        if not args.match
        or any(text in f"{m.file}:{m.line} {m.function}: {m.change}" for text in args.match)
    ]
    selected = (named_mutants() if k == 1 and not args.match else []) + chosen[k - 1 :: n]
    if args.list:
        for m, _ in selected:
            print(f"{m.file}:{m.line} {m.function}: {m.change}")
        print(f"{len(selected)} mutants")
        return
    t0 = time.perf_counter()
    if args.compiled:
        run(selected, args.timeout, compiled=True)
    elif os.environ.get("NUMBA_DISABLE_JIT") == "1":
        run_in_process(selected, args.factor, args.slack)
    else:  # plain Python needs the variable before numba is imported: start again with it
        env = {**os.environ, "NUMBA_DISABLE_JIT": "1", "MPLBACKEND": "Agg"}
        raise SystemExit(subprocess.call([sys.executable, *sys.argv], env=env))
    scored = [m for m, _ in selected if not m.named]
    killed = sum(m.status == "killed" for m in scored)
    print(
        f"score: {killed}/{len(scored)} killed ({100.0 * killed / max(len(scored), 1):.0f} %), "
        f"{time.perf_counter() - t0:.0f} s"
    )
    for m, _ in selected:
        if m.status == "survived":
            print(f"SURVIVED {m.file}:{m.line} {m.function}: {m.change}")
    for m, _ in selected:
        if m.named:
            print(f"NAMED {m.status} {m.change}: {m.killed_by}")
    if args.json:
        args.json.write_text(json.dumps([asdict(m) for m, _ in selected], indent=1))


if __name__ == "__main__":
    main()
