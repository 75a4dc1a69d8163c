"""The sweep engine: sweep files, draws, executors, resuming, outputs."""

from __future__ import annotations

import csv
import fcntl
import json
import math
import os
import pty
import re
import signal
import struct
import subprocess
import sys
import termios
import time
from pathlib import Path
from typing import Any

import numpy as np
import pytest
from process_helpers import read_until

from stsmc_pin.cli import main
from stsmc_pin.errors import ConfigError
from stsmc_pin.sweep import Sweep, run_sweep, wilson_interval

#: A quick base: the paper's arm for 1.2 s (so the window after 1 s has samples).
BASE = "[simulation]\nduration = 1.2\n"
VARY = """
[sweep]
samples = 3
seed = 11

[sweep.vary]
"plant.mass_scale" = { uniform = [0.8, 1.4] }
"controller.beta" = { loguniform = [5, 40], per_joint = false }
"faults.delay" = { choice = [0, 1] }
"controller.discretization" = { grid = ["implicit", "implicit-dc"] }
"""


def _write(tmp_path: Path, text: str, name: str = "sweep.toml") -> Path:
    path = tmp_path / name
    path.write_text(text)
    return path


def _rows(path: Path) -> list[dict[str, str]]:
    with path.open(newline="") as handle:
        return list(csv.DictReader(handle))


def _without_wall(rows: dict[int, dict[str, str]] | list[dict[str, str]]) -> list[dict[str, str]]:
    items = rows.values() if isinstance(rows, dict) else rows
    ordered = sorted(items, key=lambda r: int(r["run"]))
    return [{k: v for k, v in r.items() if k != "wall_s"} for r in ordered]


# ------------------------------------------------------------------ draws


def test_draws_depend_only_on_seed_and_index(tmp_path: Path) -> None:
    sweep = Sweep.from_toml(_write(tmp_path, BASE + VARY))
    assert sweep.n_runs == 6  # 2 grid points x 3 samples
    # Written afresh: run i's generator is the i-th child of SeedSequence(seed).
    children = np.random.SeedSequence(11).spawn(6)
    for i in (5, 0, 3):  # any order
        rng = np.random.default_rng(children[i])
        scale = rng.uniform(0.8, 1.4, 2)
        beta = math.exp(rng.uniform(math.log(5), math.log(40)))
        delay = (0, 1)[int(rng.integers(2))]
        values = sweep.values(i)
        assert values["plant.mass_scale"] == [float(x) for x in scale]
        assert values["controller.beta"] == pytest.approx(beta, rel=1e-15)
        assert values["faults.delay"] == delay
        assert values["controller.discretization"] == ("implicit", "implicit-dc")[i // 3]
    # More samples do not change the earlier runs of the first grid point.
    bigger = Sweep.from_toml(_write(tmp_path, BASE + VARY.replace("samples = 3", "samples = 9")))
    assert bigger.values(1) == sweep.values(1)


def test_grids_form_a_cartesian_product(tmp_path: Path) -> None:
    text = BASE + (
        "[sweep]\n[sweep.vary]\n"
        '"controller.discretization" = { grid = ["implicit", "explicit"] }\n'
        '"plant.mass_scale" = { grid = [1.0, 1.1, 1.2] }\n'
    )
    sweep = Sweep.from_toml(_write(tmp_path, text))
    assert sweep.samples == 1 and sweep.n_runs == 6
    points = [
        (sweep.values(i)["controller.discretization"], sweep.values(i)["plant.mass_scale"])
        for i in range(6)
    ]
    assert points == [(d, m) for d in ("implicit", "explicit") for m in (1.0, 1.1, 1.2)]
    assert sweep.columns == ["controller.discretization", "plant.mass_scale"]


def test_per_joint_columns_and_per_joint_false(tmp_path: Path) -> None:
    text = BASE + (
        "[sweep]\nsamples = 4\n[sweep.vary]\n"
        '"controller.k1.b" = { uniform = [400, 800] }\n'
        '"simulation.initial_q" = { normal = [0.0, 0.01], per_joint = false }\n'
    )
    sweep = Sweep.from_toml(_write(tmp_path, text))
    # k1.b resolves to one number, but takes one per joint: drawn per joint.
    assert sweep.columns == ["controller.k1.b[0]", "controller.k1.b[1]", "simulation.initial_q"]
    values = sweep.values(2)
    assert len(values["controller.k1.b"]) == 2 and all(
        400 <= b <= 800 for b in values["controller.k1.b"]
    )
    assert isinstance(values["simulation.initial_q"], float)


# ------------------------------------------------------------- bad input


@pytest.mark.parametrize(
    ("vary", "expected"),
    [
        ('"plant.masses" = { uniform = [1, 2] }', 'sweep.vary."plant.masses": the value 1'),
        ('"mass_scale" = { uniform = [1, 2] }', 'sweep.vary."mass_scale": expected a dotted'),
        ('"plant.mass_scale" = 1.2', 'sweep.vary."plant.mass_scale": expected a table'),
        ('"plant.mass_scale" = { gauss = [1, 2] }', 'sweep.vary."plant.mass_scale".gauss: unknown'),
        (
            '"plant.mass_scale" = { uniform = [1, 2], normal = [1, 0.1] }',
            "expected exactly one of",
        ),
        ('"plant.mass_scale" = { uniform = [2, 1] }', "uniform: expected lo <= hi"),
        ('"plant.mass_scale" = { uniform = [1] }', "uniform: expected [lo, hi]"),
        ('"plant.mass_scale" = { loguniform = [0, 1] }', "loguniform: expected 0 < lo"),
        ('"plant.mass_scale" = { normal = [1, -0.1] }', "normal: the standard deviation"),
        ('"plant.mass_scale" = { choice = [] }', "choice: expected at least one value"),
        ('"plant.mass_scale" = { uniform = [-1, 2] }', "the value -1.0 is refused: plant.mass"),
        ('"faults.delay" = { uniform = [0, 2] }', "faults.delay: expected an integer"),
        ('"plant.mass_scale" = { grid = [1], per_joint = true }', "per_joint: only for random"),
        (
            '"controller.discretization" = { choice = ["implicit", "backward"] }',
            "'backward' unknown",
        ),
    ],
)
def test_bad_sweep_keys_and_distributions_are_one_line_errors(
    tmp_path: Path, capsys: pytest.CaptureFixture[str], vary: str, expected: str
) -> None:
    path = _write(tmp_path, BASE + "[sweep]\n[sweep.vary]\n" + vary + "\n")
    assert main(["sweep", str(path), "--out", str(tmp_path / "out")]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "Traceback" not in err
    assert expected in err
    assert not (tmp_path / "out").exists()  # refused before the first run


@pytest.mark.parametrize(
    ("sweep_table", "expected"),
    [
        ("[sweep]\nsample = 3\n", "sweep.sample: unknown key"),
        ("[sweep]\nsamples = 0\n", "sweep.samples: expected an integer >= 1"),
        ("[sweep]\nseed = -1\n", "sweep.seed: expected an integer >= 0"),
        ("[sweep]\nvary = 3\n", "sweep.vary: expected a table"),
        ("", "sweep: a sweep file needs a [sweep] table"),
    ],
)
def test_bad_sweep_table(
    tmp_path: Path, capsys: pytest.CaptureFixture[str], sweep_table: str, expected: str
) -> None:
    path = _write(tmp_path, BASE + sweep_table)
    assert main(["sweep", str(path), "--out", str(tmp_path / "out")]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and expected in err


def test_a_run_that_raises_is_recorded_and_the_sweep_goes_on(tmp_path: Path) -> None:
    # A normal draw can leave the valid range: that run is an error row.
    text = BASE + (
        "[sweep]\nsamples = 6\nseed = 3\n[sweep.vary]\n"
        '"plant.mass_scale" = { normal = [1.0, 1.0], per_joint = false }\n'
    )
    sweep = Sweep.from_toml(_write(tmp_path, text))
    negative = [i for i in range(6) if sweep.values(i)["plant.mass_scale"] <= 0]
    assert negative, "seed 3 should draw a non-positive scale"
    result = run_sweep(sweep, tmp_path / "out", workers=1, figures=False, progress=False)
    rows = _rows(tmp_path / "out" / "runs.csv")
    assert [int(r["run"]) for r in rows] == list(range(6))
    for r in rows:
        if int(r["run"]) in negative:
            assert r["status"] == "error" and r["message"].startswith("plant.mass_scale")
        else:
            assert r["status"] != "error"
    assert result.summary["counts"]["error"] == len(negative)


def test_scheduler_without_distributed_says_how_to_install(
    tmp_path: Path, capsys: pytest.CaptureFixture[str], monkeypatch: pytest.MonkeyPatch
) -> None:
    monkeypatch.setitem(sys.modules, "distributed", None)  # import fails
    path = _write(tmp_path, BASE + VARY)
    code = main(["sweep", str(path), "--out", str(tmp_path / "o"), "--scheduler", "tcp://x:1"])
    assert code == 2
    assert "pip install 'stsmc_pin[distributed]'" in capsys.readouterr().err


# ------------------------------------------------------ outputs, resuming


def test_outputs_summary_and_refusing_another_sweep(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    path = _write(tmp_path, BASE + VARY)
    out = tmp_path / "out"
    assert main(["sweep", str(path), "--out", str(out), "--workers", "1"]) == 0
    rows = _rows(out / "runs.csv")
    assert [int(r["run"]) for r in rows] == list(range(6))
    assert list(rows[0])[:6] == [
        "run",
        "plant.mass_scale[0]",
        "plant.mass_scale[1]",
        "controller.beta",
        "faults.delay",
        "controller.discretization",
    ]
    summary = json.loads((out / "summary.json").read_text())
    completed = [float(r["rms_error_max"]) for r in rows if r["status"] == "completed"]
    stats = summary["metrics"]["rms_error_max"]
    assert stats["median"] == pytest.approx(float(np.median(completed)))
    assert stats["p95"] == pytest.approx(float(np.percentile(completed, 95)))
    assert stats["max"] == max(completed)
    k = sum(r["status"] == "completed" for r in rows)
    assert summary["success"]["count"] == k and summary["success"]["n"] == 6
    assert summary["success"]["ci95"] == pytest.approx(list(wilson_interval(k, 6)))
    assert (out / "hist_rms_error_max.png").stat().st_size > 0
    assert (out / "scatter_controller.beta.png").stat().st_size > 0
    # The resolved sweep.toml runs the same sweep: nothing left to run.
    capsys.readouterr()
    assert main(["sweep", str(out / "sweep.toml"), "--out", str(out)]) == 0
    assert "0 runs in" in capsys.readouterr().err
    # A different sweep in that folder is refused.
    other = _write(tmp_path, BASE + VARY.replace("seed = 11", "seed = 12"), "other.toml")
    assert main(["sweep", str(other), "--out", str(out)]) == 2
    assert "holds a different sweep" in capsys.readouterr().err


def test_keep_runs_writes_each_run(tmp_path: Path) -> None:
    path = _write(tmp_path, BASE + VARY.replace("samples = 3", "samples = 1"))
    out = tmp_path / "out"
    assert main(["sweep", str(path), "--out", str(out), "--workers", "1", "--keep-runs"]) == 0
    from stsmc_pin.result import Result

    for i in range(2):
        result = Result.load(out / "runs" / f"{i:06d}" / "run.npz")
        disc = result.meta["config"]["controller"]["discretization"]
        assert disc == ("implicit", "implicit-dc")[i]


def test_wilson_interval_matches_scipy() -> None:
    from scipy.stats import binomtest

    for k, n in ((0, 10), (3, 10), (10, 10), (57, 63), (500, 1000)):
        ci = binomtest(k, n).proportion_ci(confidence_level=0.95, method="wilson")
        assert wilson_interval(k, n) == pytest.approx((ci.low, ci.high), abs=1e-12)


# ------------------------------------------------------------ executors


@pytest.mark.slow
def test_local_pool_and_dask_give_the_same_rows(tmp_path: Path, dask_client: Any) -> None:
    sweep = Sweep.from_toml(_write(tmp_path, BASE + VARY))
    inline = run_sweep(sweep, workers=1, progress=False)
    pool = run_sweep(sweep, tmp_path / "pool", workers=2, progress=False, figures=False)
    dask = run_sweep(sweep, tmp_path / "dask", executor=dask_client, progress=False, figures=False)
    assert _without_wall(pool.rows) == _without_wall(inline.rows)
    assert _without_wall(dask.rows) == _without_wall(inline.rows)
    assert _without_wall(_rows(tmp_path / "dask" / "runs.csv")) == _without_wall(pool.rows)


def test_any_concurrent_futures_executor_gives_the_same_rows(tmp_path: Path) -> None:
    from concurrent.futures import ProcessPoolExecutor

    sweep = Sweep.from_toml(_write(tmp_path, BASE + VARY))
    inline = run_sweep(sweep, workers=1, progress=False)
    with ProcessPoolExecutor(2) as executor:
        pooled = run_sweep(sweep, tmp_path / "out", executor=executor, progress=False)
    assert _without_wall(_rows(tmp_path / "out" / "runs.csv")) == _without_wall(inline.rows)
    assert pooled.ran == sweep.n_runs


def test_progress_bar_with_eta_on_a_terminal(tmp_path: Path) -> None:
    path = _write(tmp_path, BASE + VARY)
    master, slave = pty.openpty()
    # A terminal of 24 x 100 characters (a bare pty reports none, and tqdm trims to it).
    fcntl.ioctl(slave, termios.TIOCSWINSZ, struct.pack("HHHH", 24, 100, 0, 0))
    proc = subprocess.Popen(
        [sys.executable, "-m", "stsmc_pin.cli", "sweep", str(path), "--out", str(tmp_path / "o")]
        + ["--workers", "1", "--no-figures"],
        stdin=subprocess.DEVNULL,
        stdout=subprocess.DEVNULL,
        stderr=slave,
    )
    os.close(slave)
    try:
        output = read_until(master, None, timeout=600)
    finally:
        os.close(master)
    assert proc.wait(timeout=60) == 0, output
    # tqdm's bar: runs done of 6, then [elapsed<remaining (the ETA), rate].
    assert re.search(rb"\d/6 \[\d\d:\d\d<\d\d:\d\d", output), output


#: Longer runs, so that the sweep is surely in the middle when it is disturbed.
SLOW = "[simulation]\nduration = 3.0\n" + VARY.replace("samples = 3", "samples = 4")


def _start(path: Path, out: Path, *extra: str) -> subprocess.Popen[bytes]:
    return subprocess.Popen(
        [sys.executable, "-m", "stsmc_pin.cli", "sweep", str(path), "--out", str(out), *extra],
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        start_new_session=True,
    )


def _wait_rows(path: Path, n: int, proc: subprocess.Popen[bytes], timeout: float = 240) -> None:
    t0 = time.monotonic()
    while time.monotonic() - t0 < timeout:
        if path.exists() and len(_rows(path)) >= n:
            return
        assert proc.poll() is None, proc.communicate()
        time.sleep(0.05)
    raise AssertionError("no rows")


def _each_once(path: Path, n: int) -> list[dict[str, str]]:
    rows = _rows(path)
    assert sorted(int(r["run"]) for r in rows) == list(range(n))
    return rows


@pytest.mark.slow
def test_a_killed_worker_loses_no_run(tmp_path: Path) -> None:
    psutil = pytest.importorskip("psutil")  # a dependency of distributed
    path = _write(tmp_path, SLOW)
    out = tmp_path / "out"
    proc = _start(path, out, "--workers", "2", "--no-figures")
    _wait_rows(out / "runs.csv", 1, proc)
    workers = psutil.Process(proc.pid).children()
    assert workers
    os.kill(workers[0].pid, signal.SIGKILL)
    _, err = proc.communicate(timeout=600)
    assert proc.returncode == 0, err
    rows = _each_once(out / "runs.csv", 8)
    assert all(r["status"] != "error" for r in rows)  # the lost run was run again
    reference = run_sweep(Sweep.from_toml(path), workers=1, progress=False)
    assert _without_wall(rows) == _without_wall(reference.rows)


@pytest.mark.slow
def test_a_killed_dask_worker_loses_no_run(tmp_path: Path, dask_client: Any) -> None:
    path = _write(tmp_path, SLOW)
    sweep = Sweep.from_toml(path)
    pids = list(dask_client.run(os.getpid).values())
    killed: list[int] = []

    def kill_once(_: Any) -> None:  # after the first row: the other worker is mid-run
        if not killed:
            os.kill(pids[0], signal.SIGKILL)
            killed.append(pids[0])

    out = tmp_path / "out"
    run_sweep(sweep, out, executor=dask_client, progress=False, figures=False, on_record=kill_once)
    assert killed
    rows = _each_once(out / "runs.csv", 8)
    assert all(r["status"] != "error" for r in rows)  # Dask ran the lost runs again
    reference = run_sweep(sweep, workers=1, progress=False)
    assert _without_wall(rows) == _without_wall(reference.rows)


@pytest.mark.slow
def test_an_interrupted_sweep_resumes(tmp_path: Path) -> None:
    path = _write(tmp_path, SLOW)
    out = tmp_path / "out"
    proc = _start(path, out, "--workers", "2", "--no-figures")
    _wait_rows(out / "runs.csv", 2, proc)
    os.killpg(proc.pid, signal.SIGINT)  # Ctrl-C reaches the whole process group
    _, err = proc.communicate(timeout=120)
    assert proc.returncode == 130, err
    assert b"rerun the same command" in err
    first = _rows(out / "runs.csv")
    assert 2 <= len(first) < 8
    # SIGTERM (a scheduler's stop) to the command alone: it stops its workers itself.
    proc = _start(path, out, "--workers", "2", "--no-figures")
    _wait_rows(out / "runs.csv", len(first) + 1, proc)
    proc.send_signal(signal.SIGTERM)
    _, err = proc.communicate(timeout=120)
    assert proc.returncode == 143, err
    second = _rows(out / "runs.csv")
    proc = _start(path, out, "--workers", "2", "--no-figures")
    _, err = proc.communicate(timeout=600)
    assert proc.returncode == 0, err
    rows = _each_once(out / "runs.csv", 8)
    assert rows[: len(second)] == second  # the rows written stay as they were


def test_runs_file_drops_a_cut_row(tmp_path: Path) -> None:
    path = _write(tmp_path, BASE + VARY.replace("samples = 3", "samples = 1"))
    out = tmp_path / "out"
    sweep = Sweep.from_toml(path)
    run_sweep(sweep, out, workers=1, progress=False, figures=False)
    csv_path = out / "runs.csv"
    text = csv_path.read_text()
    lines = text.splitlines(keepends=True)
    csv_path.write_text("".join(lines[:-1]) + lines[-1][:10])  # a crash mid-row
    result = run_sweep(sweep, out, workers=1, progress=False, figures=False)
    assert result.ran == 1
    assert csv_path.read_text().splitlines()[-1].split(",")[0] == "1"
    assert len(_each_once(csv_path, 2)) == 2


def test_run_sweep_refuses_bad_arguments(tmp_path: Path) -> None:
    sweep = Sweep.from_toml(_write(tmp_path, BASE + VARY))
    with pytest.raises(ConfigError, match="workers"):
        run_sweep(sweep, workers=0)
    with pytest.raises(ConfigError, match="keep_runs"):
        run_sweep(sweep, keep_runs=True)
    with pytest.raises(ConfigError, match="executor"):
        run_sweep(sweep, executor=object())
