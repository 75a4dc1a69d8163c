"""What a replay page may embed: the robot's own meshes and textures, nothing else (issue 17, cases 1, 6, 10)."""

from __future__ import annotations

import base64
import os
import subprocess
import sys
from pathlib import Path

import meshcat.geometry as mg
import pytest
from collada_helpers import collada, png, textured_robot, urdf_with_mesh
from replay_helpers import page_command_bytes, synthetic_run

from stsmc_pin.errors import ReplayError, RobotModelError
from stsmc_pin.meshes import check_mesh
from stsmc_pin.replay import check_self_contained, export_html
from stsmc_pin.robot import RobotModel

SECRET = "secret-token-7f3a9c"


@pytest.fixture
def secret(tmp_path: Path) -> Path:
    """A private file outside the robot's folder (``tmp/home/.ssh/id_rsa``)."""
    path = tmp_path / "home" / ".ssh" / "id_rsa"
    path.parent.mkdir(parents=True)
    path.write_text(f"-----BEGIN KEY-----\n{SECRET}\n", encoding="utf-8")
    return path


def _stsmc(*args: str, cwd: Path) -> subprocess.CompletedProcess[str]:
    return subprocess.run(
        [sys.executable, "-m", "stsmc_pin.cli", *args],
        cwd=cwd,
        capture_output=True,
        text=True,
        timeout=300,
        check=False,
    )


def _page_text(page: Path) -> str:
    """The page, its commands inflated, and the base64 strings in it decoded.

    A texture is embedded in base64 inside a command, and the commands are
    compressed in the page (:func:`replay_helpers.page_command_bytes`).
    """
    text = page.read_text(encoding="utf-8")
    text += "".join(c.decode("latin-1") for c in page_command_bytes(page))
    decoded = []
    for token in text.split('"'):
        if len(token) > 40 and token.isascii():
            try:
                decoded.append(base64.b64decode(token, validate=True).decode("latin-1"))
            except ValueError:
                continue
    return text + "".join(decoded)


def test_a_textured_mesh_inside_the_robot_folder_is_embedded(tmp_path: Path) -> None:
    robot = RobotModel.from_urdf(textured_robot(tmp_path / "robot"))
    page = export_html(synthetic_run(robot, duration=0.5), tmp_path / "replay.html")
    # The texture travels inside the page, as a data URL (the PNG's bytes in base64).
    assert base64.b64encode(png()).decode() in _page_text(page)


@pytest.mark.parametrize("form", ["absolute", "relative"])
def test_a_collada_texture_naming_a_private_file_is_refused(
    tmp_path: Path, secret: Path, form: str
) -> None:
    robot_dir = tmp_path / "robot"
    meshes = robot_dir / "meshes"
    ref = str(secret) if form == "absolute" else os.path.relpath(secret, meshes)
    urdf = textured_robot(robot_dir, texture=ref)
    with pytest.raises(RobotModelError) as info:
        robot = RobotModel.from_urdf(urdf).visual_model()
        # Without the check the texture is read and embedded: show it.
        export_html(synthetic_run(robot, duration=0.5), tmp_path / "replay.html")
    message = str(info.value)
    assert "mesh 'meshes/tri.dae'" in message and "outside the robot's folders" in message
    assert str(secret) in message and SECRET not in message
    assert not (tmp_path / "replay.html").exists()


def test_the_crafted_collada_stops_the_run_before_it_simulates(
    tmp_path: Path, secret: Path
) -> None:
    textured_robot(tmp_path / "robot", texture=str(secret))
    # 600 s would take half a minute: a refusal must come before the simulation.
    (tmp_path / "c.toml").write_text(
        '[robot]\nurdf = "robot/arm.urdf"\n[simulation]\nduration = 600.0\n'
    )
    proc = _stsmc("run", "c.toml", "--out", "out", cwd=tmp_path)
    assert proc.returncode == 2, proc.stderr
    lines = proc.stderr.splitlines()
    assert len(lines) == 1 and "Traceback" not in proc.stderr
    assert "robot.urdf: " in lines[0] and "texture" in lines[0] and str(secret) in lines[0]
    assert SECRET not in proc.stderr + proc.stdout
    assert not (tmp_path / "out").exists()


@pytest.mark.parametrize(
    "url", ["http://127.0.0.1:9/x.png", "https://example.org/t.png", "file:///etc/passwd", "//h/x"]
)
def test_a_texture_from_a_url_is_refused(tmp_path: Path, url: str) -> None:
    urdf = textured_robot(tmp_path / "robot", texture=url)
    with pytest.raises(RobotModelError, match="is a URL; a replay page embeds its textures"):
        RobotModel.from_urdf(urdf).visual_model()


def test_a_texture_that_is_no_image_is_refused(tmp_path: Path) -> None:
    urdf = textured_robot(tmp_path / "robot", texture="notes.png")
    (tmp_path / "robot" / "meshes" / "notes.png").write_text(SECRET)
    with pytest.raises(RobotModelError, match="is not a PNG, JPEG, GIF or BMP image"):
        RobotModel.from_urdf(urdf).visual_model()


def test_a_mesh_symlinked_to_a_private_file_is_refused(tmp_path: Path, secret: Path) -> None:
    robot_dir = tmp_path / "robot"
    (robot_dir / "meshes").mkdir(parents=True)
    (robot_dir / "meshes" / "link.obj").symlink_to(secret)
    (robot_dir / "arm.urdf").write_text(urdf_with_mesh("meshes/link.obj"))
    with pytest.raises(RobotModelError) as info:
        RobotModel.from_urdf(robot_dir / "arm.urdf").visual_model()
    assert "mesh 'meshes/link.obj' resolves to " + str(secret) in str(info.value)
    assert "outside the robot's folders" in str(info.value)


@pytest.mark.parametrize(
    ("name", "content", "fragment"),
    [
        ("box.stl", b"this is not a mesh\n" * 10, "not an STL mesh"),
        ("box.obj", b"root:x:0:0:root:/root:/bin/bash\n", "not an OBJ mesh"),
        ("box.dae", b"<html><body/></html>", "root element is <html>"),
    ],
)
def test_a_mesh_that_is_not_a_mesh_is_refused_when_the_robot_loads(
    tmp_path: Path, name: str, content: bytes, fragment: str
) -> None:
    (tmp_path / "meshes").mkdir()
    (tmp_path / "meshes" / name).write_bytes(content)
    (tmp_path / "arm.urdf").write_text(urdf_with_mesh(f"meshes/{name}"))
    (tmp_path / "c.toml").write_text('[robot]\nurdf = "arm.urdf"\n[simulation]\nduration = 600.0\n')
    proc = _stsmc("run", "c.toml", "--out", "out", cwd=tmp_path)
    assert proc.returncode == 2
    lines = proc.stderr.splitlines()
    assert len(lines) == 1 and f"mesh 'meshes/{name}'" in lines[0] and fragment in lines[0]
    assert not (tmp_path / "out").exists()  # found before anything ran or was written


def test_a_utf16_collada_with_a_doctype_is_refused(tmp_path: Path, secret: Path) -> None:
    header = f'<!DOCTYPE COLLADA [<!ENTITY s SYSTEM "{secret.as_uri()}">]>\n'
    text = collada(None, header=header).replace('encoding="utf-8"', 'encoding="utf-16"')
    (tmp_path / "meshes").mkdir()
    mesh = tmp_path / "meshes" / "tri.dae"
    mesh.write_bytes(text.encode("utf-16"))
    # The old byte pattern search for "<!DOCTYPE" cannot see it in UTF-16.
    assert b"<!DOCTYPE" not in mesh.read_bytes()
    with pytest.raises(RobotModelError, match="UTF-8|DOCTYPE"):
        check_mesh(mesh, "meshes/tri.dae", [tmp_path], "URDF arm.urdf")
    mesh.write_bytes(text.replace('encoding="utf-16"', 'encoding="utf-8"').encode("utf-8"))
    with pytest.raises(RobotModelError, match="DOCTYPE/ENTITY declarations are not accepted"):
        check_mesh(mesh, "meshes/tri.dae", [tmp_path], "URDF arm.urdf")


def test_a_command_whose_texture_is_not_embedded_is_refused() -> None:
    """The page-level check, whatever reached it: every texture a .dae names is embedded."""

    class Dae(mg.ReferenceSceneElement):
        def __init__(self, resources: dict[str, str]) -> None:
            super().__init__()
            self.resources = resources

        def lower(self) -> dict:  # type: ignore[override]
            obj = {"type": "_meshfile_object", "format": "dae", "data": collada("t.png")}
            obj["resources"] = self.resources  # type: ignore[assignment]
            return {"type": "set_object", "path": "/a", "object": {"object": obj}}

    check_self_contained(Dae({"t.png": "data:image/png;base64,AAAA"}).lower())
    with pytest.raises(ReplayError, match="texture 't.png' is not embedded"):
        check_self_contained(Dae({}).lower())
    with pytest.raises(ReplayError, match="not embedded as a data: URL"):
        check_self_contained(Dae({"t.png": "http://127.0.0.1:9/t.png"}).lower())


def test_a_mesh_changed_after_a_load_is_checked_again(tmp_path: Path, secret: Path) -> None:
    """Checked meshes are remembered per file version: a later load sees the new content."""
    (tmp_path / "meshes").mkdir()
    mesh = tmp_path / "meshes" / "box.dae"
    mesh.write_text(collada(texture=None), encoding="utf-8")
    (tmp_path / "arm.urdf").write_text(urdf_with_mesh("meshes/box.dae"))
    robot = RobotModel.from_urdf(tmp_path / "arm.urdf")
    robot.visual_model()
    robot.visual_model()  # the same file: remembered
    header = f'<!DOCTYPE COLLADA [<!ENTITY s SYSTEM "{secret.as_uri()}">]>\n'
    mesh.write_text(header + collada(texture=None), encoding="utf-8")
    with pytest.raises(RobotModelError, match="DOCTYPE"):
        robot.visual_model()
