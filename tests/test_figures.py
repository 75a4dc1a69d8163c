"""Figures: six valid PNGs, one subplot per joint, titled and labelled with units."""

from __future__ import annotations

import numpy as np
import pytest
from matplotlib.image import imread

from stsmc_pin.errors import ParameterError
from stsmc_pin.figures import FIGURES, draw_figure, write_figures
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
