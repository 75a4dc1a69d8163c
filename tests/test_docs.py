"""The documentation never goes stale: every snippet in it is run.

- Every ```python block of a page (docs/**/*.md and README.md) runs, in page
  order and in one namespace per page (a later block may use an earlier
  one's names), in a fresh temporary folder, so snippets that write files
  write there.
- Every ```bash block line that calls ``stsmc-pin`` runs as a subprocess in
  the page's folder (the ``stsmc-pin`` of the running interpreter's
  environment, found without PATH), in page order with the Python blocks, and must exit 0.
  Other lines of a bash block (``pip install``, ``cd``) are not run: the
  test runs in an installed environment. Interactive commands (a live replay that serves until Ctrl-C)
  belong in ```console blocks, which are shown but not run.
- Every ```toml block parses and validates as an experiment configuration
  (every key of a configuration is optional, so a fragment is a whole one).
- A ``--8<-- "file"`` line in a block (pymdownx.snippets) is replaced by the
  file, so included examples are checked like the rest.
- Fences may only use the languages listed in ``KNOWN_LANGUAGES``, so a typo
  (```pyhton) cannot silently drop a snippet from the test.
- docs/cli.md has one section per ``stsmc-pin`` subcommand, and every option
  it mentions exists.
- Every ``::: module`` directive of the API reference names a module that
  imports, and every public module of the package has an API page.
"""

from __future__ import annotations

import argparse
import importlib
import importlib.util
import os
import pkgutil
import re
import shlex
import shutil
import subprocess
import sys
import sysconfig
import textwrap
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import pytest

import stsmc_pin
from stsmc_pin.errors import StsmcError

if sys.version_info >= (3, 11):
    import tomllib
else:  # pragma: no cover - Python 3.10, as stsmc_pin.config
    import tomli as tomllib

ROOT = Path(__file__).resolve().parents[1]
DOCS = ROOT / "docs"
PAGES = sorted(DOCS.rglob("*.md")) + [ROOT / "README.md"]
KNOWN_LANGUAGES = {"python", "bash", "console", "text", "toml", "json", "xml", ""}
_FENCE = re.compile(r"^(?P<indent>[ \t]*)(?P<fence>`{3,}|~{3,})\s*(?P<lang>[\w+-]*)")
# Commands that run for more than a few seconds (the full demo) are marked slow.
_SLOW_COMMANDS = (
    "stsmc-pin demo",
    "stsmc-pin run",
    "stsmc-pin compare",
    "stsmc-pin robustness",
    "stsmc-pin sweep",
    "stsmc-pin tune",
)


@dataclass(frozen=True)
class Snippet:
    """One fenced code block of a page."""

    page: Path
    line: int  # 1-based line of the opening fence
    lang: str
    code: str


_INCLUDE = re.compile(r'^\s*--8<--\s+"([^"]+)"\s*$')


def _include(page: Path, line: str) -> str:
    """A pymdownx.snippets line (``--8<-- "examples/x.toml"``) replaced by the file it names."""
    m = _INCLUDE.match(line)
    if m is None:
        return line
    path = ROOT / m.group(1)  # mkdocs.yml: snippets base_path is the repository root
    assert path.is_file(), f"{page}: included file {m.group(1)} does not exist"
    return path.read_text(encoding="utf-8").rstrip("\n")


def extract_snippets(page: Path) -> list[Snippet]:
    """Fenced code blocks of a Markdown page, in order, dedented."""
    lines = page.read_text(encoding="utf-8").splitlines()
    snippets: list[Snippet] = []
    i = 0
    while i < len(lines):
        m = _FENCE.match(lines[i])
        if m is None:
            i += 1
            continue
        indent, fence, lang = m.group("indent"), m.group("fence"), m.group("lang").lower()
        start = i
        body: list[str] = []
        i += 1
        while i < len(lines) and not lines[i].strip().startswith(fence):
            body.append(lines[i][len(indent) :] if lines[i].startswith(indent) else lines[i])
            i += 1
        if i >= len(lines):
            raise AssertionError(f"{page}:{start + 1}: code fence never closed")
        body = [_include(page, line) for line in body]
        snippets.append(Snippet(page, start + 1, lang, textwrap.dedent("\n".join(body)) + "\n"))
        i += 1
    return snippets


def _rel(page: Path) -> str:
    return str(page.relative_to(ROOT))


def _commands(snippet: Snippet) -> list[str]:
    """The ``stsmc-pin`` commands of a bash block (also after ``&&``), comments removed."""
    commands = []
    for raw in snippet.code.splitlines():
        line = raw.split(" #", 1)[0].strip()
        for part in line.split("&&"):
            part = part.strip()
            if part.startswith("stsmc-pin"):
                commands.append(part)
    return commands


ALL_SNIPPETS = [s for page in PAGES for s in extract_snippets(page)]
RUN_PAGES = sorted(
    {
        s.page
        for s in ALL_SNIPPETS
        if s.lang in ("python", "toml") or (s.lang == "bash" and _commands(s))
    }
)


def _page_param(page: Path) -> object:
    slow = any(
        c.startswith(_SLOW_COMMANDS)
        for s in ALL_SNIPPETS
        if s.page == page and s.lang == "bash"
        for c in _commands(s)
    )
    return pytest.param(page, id=_rel(page), marks=[pytest.mark.slow] if slow else [])


def test_fences_use_known_languages() -> None:
    unknown = [
        f"{_rel(s.page)}:{s.line} '{s.lang}'" for s in ALL_SNIPPETS if s.lang not in KNOWN_LANGUAGES
    ]
    assert not unknown, f"code fences with a language this test does not know: {unknown}"


def test_docs_have_runnable_snippets() -> None:
    # Guards the extractor itself: these pages hold code, a command and a config.
    assert {DOCS / "theory.md", DOCS / "index.md", ROOT / "README.md"} <= set(RUN_PAGES)
    assert any(s.lang == "toml" for s in ALL_SNIPPETS)


# Command -> the files it created, so a command that two pages show (the demo is
# on the README and the quickstart) runs once; its outputs are copied instead.
_RAN: dict[str, list[Path]] = {}


def _run_python(snippet: Snippet, namespace: dict[str, object]) -> None:
    where = f"{_rel(snippet.page)}:{snippet.line}"
    try:
        exec(compile(snippet.code, where, "exec"), namespace)
    except Exception as exc:
        raise AssertionError(f"snippet at {where} failed: {exc!r}\n{snippet.code}") from exc


def _cli() -> list[str]:
    """The ``stsmc-pin`` command of the running interpreter's environment, whatever PATH is.

    The console script pip installed next to ``sys.executable`` (a venv's
    ``bin``, which need not be activated), else ``python -m stsmc_pin.cli``.
    """
    for folder in (Path(sys.executable).parent, Path(sysconfig.get_path("scripts"))):
        exe = folder / ("stsmc-pin.exe" if os.name == "nt" else "stsmc-pin")
        if exe.is_file():
            return [str(exe)]
    return [sys.executable, "-m", "stsmc_pin.cli"]


def _run_commands(snippet: Snippet, cwd: Path) -> None:
    cli = _cli()
    env = {**os.environ, "MPLBACKEND": "Agg"}
    for command in _commands(snippet):
        if command in _RAN:
            for made in _RAN[command]:
                if made.is_dir():
                    shutil.copytree(made, cwd / made.name, dirs_exist_ok=True)
                else:
                    shutil.copy2(made, cwd / made.name)
            continue
        before = set(cwd.iterdir())
        argv = [*cli, *shlex.split(command)[1:]]
        done = subprocess.run(argv, cwd=cwd, env=env, capture_output=True, text=True, timeout=300)
        assert done.returncode == 0, (
            f"{_rel(snippet.page)}:{snippet.line}: `{command}` exited {done.returncode}\n"
            f"stdout:\n{done.stdout[-2000:]}\nstderr:\n{done.stderr[-2000:]}"
        )
        _RAN[command] = sorted(set(cwd.iterdir()) - before)


def _check_toml(snippet: Snippet, cwd: Path) -> None:
    # A config fragment is a whole config (every key is optional): it must validate;
    # with a [sweep] table it is a sweep file, with a [tune] table a tune file.
    from stsmc_pin.config import Experiment
    from stsmc_pin.sweep import Sweep
    from stsmc_pin.tune import TuneSpec

    where = f"{_rel(snippet.page)}:{snippet.line}"
    try:
        data = tomllib.loads(snippet.code)
    except tomllib.TOMLDecodeError as exc:
        raise AssertionError(f"TOML block at {where} does not parse: {exc}") from exc
    try:
        if "sweep" in data:
            Sweep.from_dict(data, base_dir=cwd)
        elif "tune" in data:
            TuneSpec.from_dict(data, base_dir=cwd)
        else:
            Experiment.from_dict(data, base_dir=cwd)
    except StsmcError as exc:
        raise AssertionError(f"TOML block at {where} is not a valid configuration: {exc}") from exc


def test_cli_found_without_path() -> None:
    # A venv's tests run as /venv/bin/python -m pytest without activating it.
    env = {**os.environ, "PATH": ""}
    done = subprocess.run(
        [*_cli(), "--version"], env=env, capture_output=True, text=True, timeout=120
    )
    assert done.returncode == 0, done.stderr
    assert done.stdout.startswith("stsmc-pin ")


@pytest.mark.parametrize("page", [_page_param(p) for p in RUN_PAGES])
def test_page_snippets_run(page: Path, tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    """Python, ``stsmc-pin`` commands and TOML configs of one page, in page order."""
    monkeypatch.chdir(tmp_path)
    # Figures are drawn off-screen; no window may open.
    monkeypatch.setenv("MPLBACKEND", "Agg")
    namespace: dict[str, object] = {"__name__": "__docs__"}
    for snippet in (s for s in ALL_SNIPPETS if s.page == page):
        if snippet.lang == "python":
            _run_python(snippet, namespace)
        elif snippet.lang == "bash":
            _run_commands(snippet, tmp_path)
        elif snippet.lang == "toml":
            _check_toml(snippet, tmp_path)


def _api_directives() -> list[tuple[Path, str]]:
    found = []
    for page in sorted((DOCS / "api").glob("*.md")):
        for line in page.read_text(encoding="utf-8").splitlines():
            m = re.match(r"^:::\s+([\w.]+)", line)
            if m:
                found.append((page, m.group(1)))
    return found


def test_api_reference_names_importable_modules() -> None:
    directives = _api_directives()
    assert directives, "docs/api has no ::: directive"
    for page, name in directives:
        try:
            importlib.import_module(name)
        except ImportError as exc:
            raise AssertionError(f"{_rel(page)}: '::: {name}' does not import ({exc})") from exc


def test_every_public_module_has_an_api_page() -> None:
    documented = {name for _, name in _api_directives()}
    public = {
        info.name
        for info in pkgutil.walk_packages(stsmc_pin.__path__, prefix="stsmc_pin.")
        if not any(part.startswith("_") for part in info.name.split("."))
    }
    # A package page (``::: stsmc_pin.control``) documents its submodules too.
    missing = sorted(
        m
        for m in public
        if not any(m == d or m.startswith(d + ".") for d in documented - {"stsmc_pin"})
    )
    assert not missing, f"public modules without an API page in docs/api: {missing}"


def _subparsers() -> dict[str, argparse.ArgumentParser]:
    from stsmc_pin.cli import build_parser

    actions = [a for a in build_parser()._actions if isinstance(a, argparse._SubParsersAction)]
    assert len(actions) == 1
    return dict(actions[0].choices)


def test_cli_page_documents_every_subcommand_and_only_real_options() -> None:
    text = (DOCS / "cli.md").read_text(encoding="utf-8")
    sections = dict(
        re.findall(r"^## `stsmc-pin ([\w-]+)`\n(.*?)(?=^## |\Z)", text, flags=re.M | re.S)
    )
    parsers = _subparsers()
    assert sorted(sections) == sorted(parsers), "docs/cli.md needs one section per subcommand"
    for name, body in sections.items():
        known = {opt for action in parsers[name]._actions for opt in action.option_strings}
        shown = set(re.findall(r"(?<![\w-])--[a-z][a-z-]*", body))
        assert shown <= known, f"docs/cli.md, {name}: options {sorted(shown - known)} do not exist"


def test_api_reference_turns_sphinx_roles_into_code() -> None:
    # The griffe extension of mkdocs.yml; without it roles show as ":class:" text.
    spec = importlib.util.spec_from_file_location(
        "sphinx_roles", DOCS / "_griffe" / "sphinx_roles.py"
    )
    assert spec is not None and spec.loader is not None
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    text = "See :class:`~stsmc_pin.robot.RobotModel` and :func:`make_controller`, as::\n\n    code"
    assert module.strip_roles(text) == "See `RobotModel` and `make_controller`, as:\n\n    code"


def _math_hook() -> Any:
    """The docs' math hook of mkdocs.yml (docs/_hooks/mathml.py), loaded as a module."""
    spec = importlib.util.spec_from_file_location("mathml_hook", DOCS / "_hooks" / "mathml.py")
    assert spec is not None and spec.loader is not None
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


def test_math_hook_typesets_formulas_and_leaves_code_alone() -> None:
    hook = _math_hook()
    page = (
        "Inline \\(e = q - q_{\\mathrm{ref}}\\), in code `\\(x\\)`.\n\n"
        "$$\n\\dot s = u + \\delta\n$$\n\n"
        "```text\n$$\nnot a formula\n$$\n```\n"
    )
    html = hook.to_mathml(hook.to_placeholders(page, "test.md"), "test.md")
    assert html.count("<math") == 2
    assert 'display="block"><mrow><mover><mi>s</mi>' in html  # s with a dot over it
    assert '<mi>q</mi><mrow><mrow><mi mathvariant="normal">r</mi>' in html  # q_ref
    assert "`\\(x\\)`" in html and "```text\n$$\nnot a formula\n$$\n```" in html
    for bad in ("\\left( x", "\\foo x"):  # a syntax error; a command it does not know
        with pytest.raises(ValueError, match=r"test\.md: cannot typeset"):
            hook.to_placeholders(f"$$\n{bad}\n$$\n", "test.md")
    with pytest.raises(ValueError, match="not closed"):
        hook.to_placeholders("$$\nx\n", "test.md")


@pytest.mark.parametrize("page", ["theory.md", "configuration.md", "tutorials/metrics.md"])
def test_every_display_equation_of_a_page_becomes_mathml(page: str) -> None:
    """Each ``$$`` block of the page typesets to block MathML (no LaTeX left over)."""
    hook = _math_hook()
    text = (DOCS / page).read_text(encoding="utf-8")
    blocks = sum(1 for line in text.split("\n") if line.strip() == "$$") // 2
    assert blocks > 0
    html = hook.to_mathml(hook.to_placeholders(text, page), page)
    assert html.count('display="block"') == blocks
    assert "mathmlformula" not in html and "\\begin{" not in html
