"""Figures: six valid PNGs, one subplot per joint, titled and labelled with units."""

from __future__ import annotations

import numpy as np
import pytest
from matplotlib.image import imread

from stsmc_pin.errors import ParameterError
from stsmc_pin.figures import (
    DPI,
    FIGURES,
    _Figures,
    decimate_for_drawing,
    draw_figure,
    write_figures,
)
from stsmc_pin.result import Result

PNG_MAGIC = b"\x89PNG\r\n\x1a\n"


@pytest.fixture(scope="module")
def result() -> Result:
    t = np.linspace(0.0, 2.0, 401)
    q = np.stack([np.sin(np.pi * t), np.cos(np.pi * t), 0.5 * t], axis=1)
    ref = q + 0.01 * np.exp(-t)[:, None]
    return Result(
        t=t, q=q, v=np.gradient(q, t, axis=0), q_ref=ref, v_ref=np.gradient(ref, t, axis=0),
        tau=3.0 * q, s=q - ref, k1=np.ones_like(q), k2=np.ones_like(q),
        joint_names=["shoulder", "elbow", "wrist"], status="diverged",
        meta={"controller": "BfStaController", "discretization": "implicit", "rate_hz": 200.0},
    )  # fmt: skip


def test_writes_six_valid_pngs(result: Result, tmp_path) -> None:
    paths = write_figures(result, tmp_path / "figs")
    assert [p.name for p in paths] == [f"{name}.png" for name in FIGURES]
    assert len(paths) == 6
    for path in paths:
        assert path.read_bytes()[:8] == PNG_MAGIC
        image = imread(path)
        assert image.shape[0] > 200 and image.shape[1] > 200
        assert image[..., :3].std() > 0.01  # something is drawn, not a blank canvas
    assert not list((tmp_path / "figs").glob(".*.tmp"))  # atomic writes left no temp file


def test_one_subplot_per_joint_with_labels(result: Result) -> None:
    for name in FIGURES:
        fig = draw_figure(result, name)
        axes = fig.get_axes()
        assert len(axes) == 3
        assert "[" in axes[0].get_ylabel() and axes[-1].get_xlabel() == "time [s]"
        assert axes[1].get_title() == "joint 2: elbow"
        assert axes[0].get_legend() is not None
        title = fig.get_suptitle()
        assert "implicit" in title and "200 Hz" in title and "DIVERGED" in title
    positions = draw_figure(result, "positions").get_axes()[0]
    assert len(positions.get_lines()) == 2  # simulated and reference


def test_unknown_figure_name(result: Result, tmp_path) -> None:
    with pytest.raises(ParameterError, match="torques"):
        write_figures(result, tmp_path, names=["torque"])


def test_a_decimated_line_keeps_the_global_min_max_and_each_columns_extremes() -> None:
    # 15 s at 1 kHz with a one-sample spike up and one down inside a fast
    # oscillation: the drawn line has far fewer points, both spikes, and in
    # each run of samples the same extremes as the full line.
    n = 15001
    t = np.arange(n) * 1e-3
    rng = np.random.default_rng(3)
    tau = np.sin(2 * np.pi * 0.5 * t) + 0.05 * rng.standard_normal(n)
    tau[4321], tau[9876] = 7.5, -6.25
    zeros = np.zeros((n, 1))
    run = Result(t=t, q=zeros, v=zeros, q_ref=zeros, v_ref=zeros, tau=tau[:, None], s=zeros,
                 k1=zeros, k2=zeros, joint_names=["j"], meta={"dt": 1e-3})  # fmt: skip
    line = draw_figure(run, "torques").get_axes()[0].get_lines()[0]
    x, y = np.asarray(line.get_xdata()), np.asarray(line.get_ydata())
    assert len(y) < n / 4
    assert y.max() == 7.5 and y.min() == -6.25
    assert x[np.argmax(y)] == t[4321] and x[np.argmin(y)] == t[9876]
    assert x[0] == t[0] and x[-1] == t[-1] and np.all(np.diff(x) > 0)
    # Every run of n / 880 samples (one pixel column of the 8 in x 110 dpi
    # figure) keeps its own largest and smallest sample.
    per = -(-n // 880)
    drawn = dict(zip(x.tolist(), y.tolist(), strict=True))
    for start in range(0, n, per):
        run_t, run_y = t[start : start + per], tau[start : start + per]
        assert drawn.get(run_t[np.argmax(run_y)]) == run_y.max()
        assert drawn.get(run_t[np.argmin(run_y)]) == run_y.min()
    t_kept, y_kept = decimate_for_drawing(t, tau, 100)
    assert len(t_kept) <= 2 * 100 + 2 and {7.5, -6.25} <= set(y_kept)
    short_t, short_y = decimate_for_drawing(t[:300], tau[:300], 100)
    assert short_y is tau[:300] or np.array_equal(short_y, tau[:300])  # few samples: as is


def test_figures_drawn_over_the_shared_pixels_equal_full_draws(result: Result, tmp_path) -> None:
    """write_figures draws the frames, time axes and titles once and each figure's own
    parts over them; every PNG is pixel for pixel matplotlib's full draw of that figure."""
    paths = write_figures(result, tmp_path)
    full = _Figures(result)  # the same figure drawn whole, figure after figure
    for path, name in zip(paths, FIGURES, strict=True):
        out = tmp_path / f"full-{name}.png"
        full.draw(name).savefig(out, format="png", dpi=DPI)
        fast, slow = imread(path)[..., :3], imread(out)[..., :3]
        assert fast.shape == slow.shape
        np.testing.assert_array_equal(fast, slow, err_msg=name)
