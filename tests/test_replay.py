"""Replay page without a browser: offline, the expected animation, size budgets."""

from __future__ import annotations

import re
from html.parser import HTMLParser
from pathlib import Path
from typing import Any

import numpy as np
import pytest
from replay_helpers import animation_of, page_commands, synthetic_run

from stsmc_pin import ParameterError
from stsmc_pin.cli import main
from stsmc_pin.replay import MAX_FRAMES, ReplayError, export_html, frame_times
from stsmc_pin.result import Result
from stsmc_pin.robot import RobotModel

#: Page budgets for a 10 s run at 30 fps: the viewer code (~0.85 MB) plus the
#: robot's geometry plus ~125 B per visual geometry per frame. The 2-link arm
#: is made of primitives (5 geometries); the UR5 embeds 7 Collada meshes.
BUDGET_TWO_LINK = 1_500_000
BUDGET_UR5 = 11_000_000


@pytest.fixture(scope="module")
def two_link_page(tmp_path_factory: pytest.TempPathFactory, two_link: RobotModel) -> Path:
    return export_html(synthetic_run(two_link), tmp_path_factory.mktemp("page") / "replay.html")


@pytest.fixture(scope="module")
def ur5_page(tmp_path_factory: pytest.TempPathFactory, ur5: RobotModel) -> Path:
    return export_html(synthetic_run(ur5), tmp_path_factory.mktemp("page") / "replay.html")


# ---------------------------------------------------------------- frames
def test_frame_times_follow_fps_and_time_scale() -> None:
    t = np.linspace(0.0, 4.0, 4001)
    # 4 s at 30 fps in real time: 0, 1/30, ..., 4 s -> 121 frames.
    assert len(frame_times(t, 30.0)) == 121
    # Twice as fast: 2 s of playback, 61 frames 1/15 s of simulation apart.
    fast = frame_times(t, 30.0, 2.0)
    assert len(fast) == 61
    np.testing.assert_allclose(np.diff(fast), 2.0 / 30.0)
    # Slow motion: 8 s of playback.
    assert len(frame_times(t, 30.0, 0.5)) == 241
    # A final time off the grid is not exceeded.
    assert frame_times(np.array([0.0, 0.05]), 30.0)[-1] <= 0.05


@pytest.mark.parametrize(
    ("fps", "time_scale"),
    [
        (0.0, 1.0),
        (-30.0, 1.0),
        (1000.0, 1.0),
        (30.0, 0.0),
        (np.nan, 1),
        ("fast", 1.0),
        (30.0, None),
    ],
)
def test_frame_times_refuse_bad_rates(fps: float, time_scale: float) -> None:
    with pytest.raises(ParameterError, match="fps|time_scale"):
        frame_times(np.linspace(0, 1, 11), fps, time_scale)


@pytest.mark.parametrize(
    ("t_end", "time_scale"), [(10.0, 1e-6), (1e6, 1.0), (1e300, 1e-300), (3600.0 * 1.2, 1.0)]
)
def test_frame_count_is_capped_before_any_frame_is_made(t_end: float, time_scale: float) -> None:
    # Issue 17, case 2: t stretched by 1e6, or --time-scale 1e-6, made frames without bound.
    with pytest.raises(ParameterError, match=f"more than the {MAX_FRAMES} a replay holds"):
        frame_times(np.array([0.0, t_end]), 30.0, time_scale)
    # An hour at 30 fps is the cap itself.
    assert frame_times(np.array([0.0, 3599.0]), 30.0).size == 3599 * 30 + 1 <= MAX_FRAMES


def test_cli_time_scale_that_makes_too_many_frames_is_one_line(
    tmp_path: Path, two_link: RobotModel, capsys: pytest.CaptureFixture[str]
) -> None:
    run = synthetic_run(two_link, duration=1.0).save(tmp_path / "run.npz")
    argv = ["replay", str(run), "--html", str(tmp_path / "r.html"), "--time-scale", "1e-6"]
    assert main(argv) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "raise --time-scale or lower --fps" in err
    assert not (tmp_path / "r.html").exists()


def test_page_holds_one_track_per_geometry_with_expected_frames(
    two_link_page: Path, two_link: RobotModel
) -> None:
    clips = animation_of(page_commands(two_link_page))
    paths = {c["path"] for c in clips}
    visuals = [g.name for g in two_link.visual_model().geometryObjects]
    assert paths == {f"/meshcat/stsmc_pin/robot/visuals/{n}" for n in visuals} | {
        "/meshcat/stsmc_pin/reference/marker"
    }
    for clip in clips:
        assert clip["clip"]["fps"] == 30.0
        for track in clip["clip"]["tracks"]:
            # A 10 s log at 1 kHz becomes 10 s * 30 fps + 1 frames, in order.
            assert [k["time"] for k in track["keys"]] == list(range(301))


def test_animated_tip_follows_the_two_link_forward_kinematics(two_link_page: Path) -> None:
    """The tip mass track equals the closed-form tip of the arm at the frame times."""
    run = synthetic_run(RobotModel.default())
    clips = {c["path"]: c["clip"] for c in animation_of(page_commands(two_link_page))}
    track = next(
        tr
        for tr in clips["/meshcat/stsmc_pin/robot/visuals/link2_1"]["tracks"]
        if tr["name"] == ".position"
    )
    times = np.arange(301) / 30.0
    q1 = np.interp(times, run.t, run.q[:, 0])
    q2 = np.interp(times, run.t, run.q[:, 1])
    # Unit links turning about -y: the tip is in the x-z plane.
    tip = np.column_stack(
        [np.cos(q1) + np.cos(q1 + q2), np.zeros_like(q1), np.sin(q1) + np.sin(q1 + q2)]
    )
    np.testing.assert_allclose([k["value"] for k in track["keys"]], tip, atol=1e-9)
    # The reference marker follows q_ref, not q: they start 0.3 rad apart.
    marker = clips["/meshcat/stsmc_pin/reference/marker"]["tracks"][0]["keys"][0]["value"]
    qr = run.q_ref[0]
    ref_tip = [np.cos(qr[0]) + np.cos(qr.sum()), 0.0, np.sin(qr[0]) + np.sin(qr.sum())]
    np.testing.assert_allclose(marker, ref_tip, atol=1e-9)
    assert np.linalg.norm(np.subtract(marker, tip[0])) > 0.1


def test_time_scale_and_fps_change_the_frames(tmp_path: Path, two_link: RobotModel) -> None:
    run = synthetic_run(two_link, duration=2.0)
    page = export_html(run, tmp_path / "r.html", fps=10.0, time_scale=2.0, show_reference=False)
    clips = animation_of(page_commands(page))
    # No reference: only the robot's geometry is animated.
    assert all("/reference" not in c["path"] for c in clips)
    assert not any("reference" in c["path"] for c in page_commands(page))
    keys = clips[0]["clip"]["tracks"][0]["keys"]
    assert clips[0]["clip"]["fps"] == 10.0
    assert len(keys) == 11  # 2 s played twice as fast at 10 fps: 1 s, 11 frames


def test_diverged_run_replays_its_finite_part(tmp_path: Path, two_link: RobotModel) -> None:
    run = synthetic_run(two_link, duration=2.0)
    run.q[1500:] = np.nan
    run.status = "diverged"
    clips = animation_of(page_commands(export_html(run, tmp_path / "r.html")))
    keys = clips[0]["clip"]["tracks"][0]["keys"]
    assert len(keys) == 45  # samples up to t = 1.499 s: frames 0 .. 44 (1.467 s)
    assert all(np.all(np.isfinite(k["value"])) for k in keys)


def test_result_from_another_robot_is_refused_and_writes_nothing(
    tmp_path: Path, two_link: RobotModel, ur5: RobotModel
) -> None:
    run = synthetic_run(two_link, duration=0.5)
    wrong = Result(**{**run.__dict__, "robot": ur5.source})
    with pytest.raises(ReplayError, match="do not match"):
        export_html(wrong, tmp_path / "r.html")
    assert list(tmp_path.iterdir()) == []


def test_replay_from_saved_run_rebuilds_the_example_robot(tmp_path: Path, ur5: RobotModel) -> None:
    saved = synthetic_run(ur5, duration=1.0).save(tmp_path / "run.npz")
    page = export_html(Result.load(saved), tmp_path / "r.html")
    meshes = [
        c for c in page_commands(page) if c["type"] == "set_object" and "visuals" in c["path"]
    ]
    assert len(meshes) == len(ur5.visual_model().geometryObjects)
    assert all(m["object"]["object"]["format"] == "dae" for m in meshes)


# ---------------------------------------------------------------- offline
class _ResourceCollector(HTMLParser):
    """Every attribute, tag and CSS construct through which HTML loads something."""

    LOADING_ATTRIBUTES = {"src", "href", "srcset", "poster", "data", "action", "background"}

    def __init__(self) -> None:
        super().__init__()
        self.references: list[str] = []
        self.tags: list[str] = []
        self.scripts: list[str] = []
        self._in: str | None = None

    def handle_starttag(self, tag: str, attrs: list[tuple[str, str | None]]) -> None:
        self.tags.append(tag)
        for name, value in attrs:
            if name in self.LOADING_ATTRIBUTES or (name == "style" and value and "url(" in value):
                self.references.append(f"{tag} {name}={value}")
        self._in = tag
        if tag == "script":
            self.scripts.append("")

    def handle_endtag(self, tag: str) -> None:
        self._in = None

    def handle_data(self, data: str) -> None:
        if self._in == "style":
            self.references += re.findall(r"url\([^)]*\)|@import[^;]*", data)
        if self._in == "script":
            self.scripts[-1] += data  # the parser may hand a script over in pieces


def _strings(obj: Any, key: str = "") -> list[tuple[str, str]]:
    """All (key, string) pairs of a decoded command, recursively."""
    if isinstance(obj, str):
        return [(key, obj)]
    if isinstance(obj, dict):
        return [p for k, v in obj.items() for p in _strings(v, str(k))]
    if isinstance(obj, list):
        return [p for v in obj for p in _strings(v, key)]
    return []


@pytest.mark.parametrize("page_fixture", ["two_link_page", "ur5_page"])
def test_page_loads_nothing_from_outside(page_fixture: str, request: pytest.FixtureRequest) -> None:
    page: Path = request.getfixturevalue(page_fixture)
    parser = _ResourceCollector()
    parser.feed(page.read_text(encoding="utf-8"))
    # No element or stylesheet of the page points anywhere.
    assert parser.references == []
    assert not {"link", "iframe", "img", "object", "embed", "base"} & set(parser.tags)
    # Two inline scripts: meshcat's viewer and the scene; the scene only decodes
    # embedded commands (no fetch, no XHR, no dynamic import).
    viewer, scene = parser.scripts
    assert len(viewer) > 500_000
    assert not re.search(r"fetch\(|XMLHttpRequest|import\(|https?:", scene)
    # Inside the commands, every resource (Collada textures, images) is a data: URL.
    for command in page_commands(page):
        for key, value in _strings(command):
            if key in {"url", "resources"} or re.match(r"(https?|file|ftp):|//", value):
                assert value.startswith("data:"), (key, value[:80])


def test_page_sizes_within_budget(two_link_page: Path, ur5_page: Path) -> None:
    assert two_link_page.stat().st_size <= BUDGET_TWO_LINK
    assert ur5_page.stat().st_size <= BUDGET_UR5


def test_downsampling_bounds_the_page_whatever_the_log_rate(
    tmp_path: Path, two_link: RobotModel
) -> None:
    """A 10 kHz log gives the same page size as a 1 kHz log: frames come from fps."""
    slow = export_html(synthetic_run(two_link, 2.0, 1e-3), tmp_path / "a.html")
    fast = export_html(synthetic_run(two_link, 2.0, 1e-4), tmp_path / "b.html")
    assert abs(slow.stat().st_size - fast.stat().st_size) < 1_000
    # Doubling fps adds about the animation's size again, not the whole page:
    # 60 more frames of float32 tracks, 36 bytes per geometry (position,
    # quaternion and their frame times) and 16 for the marker, base64-encoded
    # after a compression that gains little on them.
    double = export_html(synthetic_run(two_link, 2.0, 1e-3), tmp_path / "c.html", fps=60.0)
    grown = double.stat().st_size - slow.stat().st_size
    geometries = len(two_link.visual_model().geometryObjects)
    raw = 60 * (36 * geometries + 16)
    assert 0.3 * raw < grown < 2.0 * raw
    assert grown < 0.05 * slow.stat().st_size


# ---------------------------------------------------------------- command
def test_cli_writes_the_page(tmp_path: Path, two_link: RobotModel) -> None:
    run = synthetic_run(two_link, duration=1.0).save(tmp_path / "run.npz")
    out = tmp_path / "replay.html"
    assert main(["replay", str(run), "--html", str(out), "--fps", "20", "--time-scale", "0.5"]) == 0
    keys = animation_of(page_commands(out))[0]["clip"]["tracks"][0]["keys"]
    assert len(keys) == 41  # 1 s in slow motion: 2 s of playback at 20 fps


@pytest.mark.parametrize("damage", ["missing", "truncated"])
def test_cli_bad_run_file_is_one_line_and_status_2(
    damage: str, tmp_path: Path, two_link: RobotModel, capsys: pytest.CaptureFixture[str]
) -> None:
    run = tmp_path / "run.npz"
    if damage == "truncated":
        synthetic_run(two_link, duration=1.0).save(run)
        run.write_bytes(run.read_bytes()[: run.stat().st_size // 2])
    assert main(["replay", str(run), "--html", str(tmp_path / "r.html")]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "run.npz" in err
    assert not (tmp_path / "r.html").exists()


def test_cli_needs_one_mode(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    with pytest.raises(SystemExit) as stop:
        main(["replay", str(tmp_path / "run.npz")])
    assert stop.value.code == 2
    assert "--html" in capsys.readouterr().err
    assert main(["replay", "x.npz", "--html", "x.html", "--zmq-url", "tcp://127.0.0.1:1"]) == 2
    assert "--zmq-url" in capsys.readouterr().err


def test_pack_commands_stores_a_shared_mesh_once_and_rebuilds_every_command() -> None:
    import umsgpack

    from stsmc_pin.replay import SHARED_BYTES, pack_commands

    mesh = "solid x\n" + "facet normal 0 0 1\n" * 2000  # a mesh file's text, 38 kB
    other = bytes(range(256)) * 40  # a binary of 10 kB
    commands = [
        umsgpack.packb({"type": "set_object", "path": "/a", "object": {"data": mesh}}),
        umsgpack.packb({"type": "set_object", "path": "/b", "object": {"data": mesh, "x": other}}),
        umsgpack.packb({"type": "set_transform", "path": "/b", "matrix": [1.0] * 16}),
    ]
    data, segments, parts = pack_commands(iter(commands))
    rebuilt = [b"".join(data[o : o + n] for o, n in (segments[k] for k in p)) for p in parts]
    assert rebuilt == commands
    # The mesh's bytes are in the data once, though two commands hold them.
    assert data.count(mesh.encode()) == 1
    assert len(data) < sum(len(c) for c in commands) - len(mesh) + 100
    assert len(parts[2]) == 1 and len(commands[2]) < SHARED_BYTES  # small: kept whole
