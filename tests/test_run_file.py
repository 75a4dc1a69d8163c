"""run.npz checked before it is loaded (issue 17, cases 2 and 3): one line, exit 2, bounded memory."""

from __future__ import annotations

import json
import subprocess
import sys
import textwrap
import zipfile
from pathlib import Path
from typing import Any

import numpy as np
import pytest
from replay_helpers import synthetic_run

from stsmc_pin.cli import main
from stsmc_pin.errors import ResultFileError
from stsmc_pin.result import Result
from stsmc_pin.robot import RobotModel
from stsmc_pin.run_file import MAX_META_DEPTH, MAX_RESULT_BYTES


@pytest.fixture(scope="module")
def good(tmp_path_factory: pytest.TempPathFactory, two_link: RobotModel) -> dict[str, Any]:
    """The arrays of a valid 1 s run, to break one at a time."""
    path = synthetic_run(two_link, duration=1.0).save(tmp_path_factory.mktemp("good") / "run.npz")
    with np.load(path) as data:
        return {k: data[k] for k in data.files}


def _meta(good: dict[str, Any], **changes: Any) -> np.ndarray:
    meta = json.loads(str(good["meta"]))
    meta.update(changes)
    return np.array(json.dumps(meta))


def _robot(good: dict[str, Any], **changes: Any) -> np.ndarray:
    robot = json.loads(str(good["meta"]))["robot"]
    robot.update(changes)
    return _meta(good, robot=robot)


#: case: (array changes made from the good run (a function of it), fragment of the message).
CASES: dict[str, tuple[Any, str]] = {
    "meta_list": (lambda g: {"meta": np.array("[]")}, "meta: expected a JSON object, got list"),
    "meta_number": (lambda g: {"meta": np.array("5")}, "meta: expected a JSON object, got int"),
    "meta_not_json": (lambda g: {"meta": np.array("{")}, "meta: not JSON"),
    "meta_deep": (
        lambda g: {"meta": np.array("[" * 100_000 + "]" * 100_000)},
        "meta: nested deeper than JSON can be read",
    ),
    "meta_moderately_deep": (
        lambda g: {"meta": _meta(g, extra=json.loads("[" * 500 + "]" * 500))},
        f"nested more than {MAX_META_DEPTH} levels deep",
    ),
    "robot_number": (lambda g: {"meta": _meta(g, robot=5)}, "meta.robot: expected an object"),
    "gravity_text": (lambda g: {"meta": _robot(g, gravity="abc")}, "meta.robot.gravity: expected"),
    "gravity_list": (lambda g: {"meta": _robot(g, gravity=[1, 2])}, "meta.robot.gravity: expected"),
    "locked_number": (
        lambda g: {"meta": _robot(g, locked_joints=5)},
        "meta.robot.locked_joints: expected a list of strings",
    ),
    "robot_kind": (lambda g: {"meta": _robot(g, kind="sdf")}, "meta.robot.kind: expected one of"),
    "message_number": (lambda g: {"meta": _meta(g, message=12)}, "meta.message: expected a string"),
    "status_unknown": (lambda g: {"meta": _meta(g, status="great")}, "meta.status: expected one"),
    "t_scalar": (lambda g: {"t": np.array(1.0)}, "t: expected a 1-D array"),
    "t_ends_in_nan": (lambda g: {"t": np.r_[g["t"][:-1], np.nan]}, "is nan, expected finite"),
    "t_ends_in_inf": (lambda g: {"t": np.r_[g["t"][:-1], np.inf]}, "is inf, expected finite"),
    "t_decreasing": (lambda g: {"t": g["t"][::-1].copy()}, "t must increase, but t[1]"),
    "q_strings": (lambda g: {"q": g["q"].astype(str)}, "q: expected real numbers"),
    "q_complex": (lambda g: {"q": g["q"] + 1j}, "q: expected real numbers"),
    "q_short": (lambda g: {"q": g["q"][:-1]}, "inconsistent shapes: q is"),
    "names_numbers": (lambda g: {"joint_names": np.arange(2.0)}, "joint_names: expected"),
}


@pytest.mark.parametrize("case", sorted(CASES))
def test_bad_run_file_is_one_line_and_exit_2(
    case: str, good: dict[str, Any], tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    changes, fragment = CASES[case]
    path = tmp_path / "run.npz"
    np.savez(path, **{**good, **changes(good)})
    with pytest.raises(ResultFileError, match="result file "):
        Result.load(path)
    assert main(["replay", str(path), "--html", str(tmp_path / "r.html")]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and fragment in err, err
    assert str(path) in err and not (tmp_path / "r.html").exists()


def test_stretched_times_are_refused_by_the_frame_cap(
    good: dict[str, Any], tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    path = tmp_path / "run.npz"
    np.savez(path, **{**good, "t": good["t"] * 1e6})
    assert main(["replay", str(path), "--html", str(tmp_path / "r.html")]) == 2
    assert "frames, more than the" in capsys.readouterr().err


def _with_member(good: dict[str, Any], path: Path, name: str, write: Any) -> None:
    """The good run, with member ``name``.npy written by ``write(handle)`` instead."""
    with zipfile.ZipFile(path, "w", zipfile.ZIP_DEFLATED) as archive:
        for key, value in good.items():
            with archive.open(f"{key}.npy", "w", force_zip64=True) as handle:
                if key == name:
                    write(handle)
                else:
                    np.lib.format.write_array(handle, np.asarray(value))


def test_a_header_declaring_a_huge_shape_is_refused_from_the_headers(
    good: dict[str, Any], tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    def lying(handle: Any) -> None:
        header = {"descr": "<f8", "fortran_order": False, "shape": (10**12,)}
        np.lib.format.write_array_header_1_0(handle, header)
        handle.write(np.zeros(10).tobytes())

    path = tmp_path / "run.npz"
    _with_member(good, path, "t", lying)
    assert main(["replay", str(path), "--html", str(tmp_path / "r.html")]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "declares shape (1000000000000,)" in err


#: Run in a child whose address space is capped at what it uses plus LIMIT_MB.
_LIMITED = textwrap.dedent(
    """
    import resource, sys
    from stsmc_pin.cli import main
    import stsmc_pin.replay  # imported before the cap: the cap is for the file
    with open("/proc/self/status") as f:
        vm = next(int(line.split()[1]) * 1024 for line in f if line.startswith("VmSize:"))
    limit = vm + {limit_mb} * 2**20
    resource.setrlimit(resource.RLIMIT_AS, (limit, limit))
    sys.exit(main(["replay", sys.argv[1], "--html", sys.argv[2]]))
    """
)


def _replay_limited(path: Path, page: Path) -> subprocess.CompletedProcess[str]:
    """``stsmc-pin replay path --html page`` with 400 MB of address space to spare."""
    return subprocess.run(
        [sys.executable, "-c", _LIMITED.format(limit_mb=400), str(path), str(page)],
        capture_output=True,
        text=True,
        timeout=300,
        check=False,
    )


def test_a_size_bomb_is_refused_in_bounded_memory(good: dict[str, Any], tmp_path: Path) -> None:
    """1.2 GB of zeros deflated to about 1.2 MB, under a 400 MB address-space limit."""
    nv = good["q"].shape[1]
    rows = 1_200_000_000 // (8 * nv)

    def bomb(handle: Any) -> None:
        header = {"descr": "<f8", "fortran_order": False, "shape": (rows, nv)}
        np.lib.format.write_array_header_1_0(handle, header)
        chunk = bytes(1 << 22)
        for _ in range(rows * nv * 8 // len(chunk)):
            handle.write(chunk)
        handle.write(bytes(rows * nv * 8 % len(chunk)))

    path = tmp_path / "bomb.npz"
    _with_member(good, path, "q", bomb)
    assert path.stat().st_size < 5_000_000
    proc = _replay_limited(path, tmp_path / "r.html")
    assert proc.returncode == 2, proc.stderr[-2000:]
    lines = proc.stderr.splitlines()
    assert len(lines) == 1, proc.stderr[-2000:]
    assert f"more than the {MAX_RESULT_BYTES} a run file may hold" in lines[0]


def test_a_good_run_file_loads_under_the_same_limit(good: dict[str, Any], tmp_path: Path) -> None:
    """Control for the test above: the limit leaves room for a normal replay."""
    path = tmp_path / "run.npz"
    np.savez(path, **good)
    proc = _replay_limited(path, tmp_path / "r.html")
    assert proc.returncode == 0, proc.stderr[-2000:]
    assert (tmp_path / "r.html").is_file()
