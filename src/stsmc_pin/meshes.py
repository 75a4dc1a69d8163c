"""The mesh files a robot may use: inside its folders, real meshes, nothing fetched.

A replay page embeds every mesh of the robot and every texture its COLLADA
files name, and it is a file users share; so before a model is built (and
long before anything is embedded) each mesh a URDF names is checked:

* its real path (symlinks followed) lies inside one of the robot's folders:
  the URDF's folder, the ``package_dirs`` given, the package folder a
  ``package://NAME/...`` URI resolved to, and example-robot-data's folder for
  its robots;
* it is a mesh of a format the replay draws (``.stl``, ``.obj``, ``.dae``),
  and its content is one (an STL's size matches its triangle count, every
  OBJ line is an OBJ statement, a COLLADA file is UTF-8 XML whose root is
  ``<COLLADA>``, parsed by :mod:`defusedxml` with no DOCTYPE, entity or
  external reference);
* each texture a COLLADA file names is a relative or absolute file path (no
  URL), inside the robot's folders, and an image (PNG, JPEG, GIF or BMP).

Every refusal is a :class:`~stsmc_pin.errors.RobotModelError` naming the
mesh and the path.
"""

from __future__ import annotations

import re
import struct
from collections.abc import Iterable, Sequence
from pathlib import Path
from xml.etree.ElementTree import Element

import defusedxml.ElementTree as SafeET
from defusedxml import DefusedXmlException

from stsmc_pin.errors import RobotModelError

#: Mesh formats the replay draws (Pinocchio's meshcat converter), by suffix.
MESH_SUFFIXES = (".stl", ".obj", ".dae")
#: File signatures of the texture images a page may embed.
_IMAGE_MAGIC = (b"\x89PNG\r\n\x1a\n", b"\xff\xd8\xff", b"GIF87a", b"GIF89a", b"BM")
#: Statements of the OBJ format (Wavefront), the first word of every line.
_OBJ_KEYWORDS = frozenset(
    [
        "v",
        "vt",
        "vn",
        "vp",
        "f",
        "l",
        "p",
        "o",
        "g",
        "s",
        "usemtl",
        "mtllib",
        "cstype",
        "deg",
        "bmat",
        "step",
        "curv",
        "curv2",
        "surf",
        "parm",
        "trim",
        "hole",
        "scrv",
        "sp",
        "end",
        "con",
        "mg",
        "lod",
        "maplib",
        "usemap",
        "c_interp",
        "d_interp",
        "bevel",
        "shadow_obj",
        "trace_obj",
        "ctech",
        "stech",
        "call",
        "csh",
    ]
)
#: A URL scheme (``http:``, ``file:``, ``data:``) or a network path (``//host``).
_URL = re.compile(r"^(?:[A-Za-z][A-Za-z0-9+.-]*:|//)")
_COLLADA_NS = "{http://www.collada.org/2005/11/COLLADASchema}"


def parse_xml(raw: bytes, what: str) -> Element:
    """Parse XML with no DOCTYPE, entity or external reference (defusedxml).

    Args:
        raw: The file's bytes (any encoding its declaration states).
        what: The file, for messages (``"URDF arm.urdf"``).

    Raises:
        RobotModelError: A DOCTYPE or entity declaration, or not well-formed.
    """
    try:
        return SafeET.fromstring(raw, forbid_dtd=True)
    except DefusedXmlException:
        raise RobotModelError(f"{what}: XML DOCTYPE/ENTITY declarations are not accepted") from None
    except SafeET.ParseError as exc:
        raise RobotModelError(f"{what}: not well-formed XML ({exc})") from None


def inside(path: Path, roots: Iterable[Path]) -> bool:
    """Whether the real path of ``path`` (symlinks followed) lies in one of ``roots``."""
    real = path.resolve()
    return any(real.is_relative_to(root.resolve()) for root in roots)


def _folders(roots: Sequence[Path]) -> str:
    return ", ".join(str(r) for r in roots)


def check_mesh(path: Path, name: str, roots: Sequence[Path], where: str) -> Path:
    """Check one mesh file a URDF names; return its real path.

    Args:
        path: The file the mesh reference resolved to.
        name: The reference as written in the URDF (for messages).
        roots: The robot's folders.
        where: The URDF, for messages (``"URDF /a/arm.urdf"``).

    Raises:
        RobotModelError: Outside the robot's folders, an unsupported format,
            content that is not that format, or a COLLADA file that is unsafe
            or names a texture that is not allowed.
    """
    what = f"{where}: mesh '{name}'"
    real = path.resolve()
    if not inside(real, roots):
        raise RobotModelError(
            f"{what} resolves to {real}, outside the robot's folders ({_folders(roots)}); "
            "put it there or add its folder to package_dirs"
        )
    suffix = real.suffix.lower()
    if suffix not in MESH_SUFFIXES:
        raise RobotModelError(
            f"{what}: format '{suffix or real.name}' not supported; accepted: "
            f"{', '.join(MESH_SUFFIXES)}"
        )
    try:
        stat = real.stat()
        key = (str(real), stat.st_dev, stat.st_ino, stat.st_size, stat.st_mtime_ns)
        textures = _CHECKED.get(key)
        if textures is None:
            textures = _check_content(real.read_bytes(), suffix, what)
    except OSError as exc:
        raise RobotModelError(f"{what}: cannot read {real} ({exc.strerror or exc})") from None
    if len(_CHECKED) >= _CHECKED_MAX:
        _CHECKED.clear()
    _CHECKED[key] = textures
    for texture in textures:
        check_texture(texture, real, roots, what)
    return real


#: Mesh files whose content passed :func:`check_mesh` in this process, by
#: (path, device, inode, size, modification time): the texture names each
#: names. A robot is loaded several times per run (the model, the replay's
#: model and visual geometry) and per sweep run, and parsing its COLLADA
#: files was most of the cost; a file that changes is checked again.
_CHECKED: dict[tuple[str, int, int, int, int], tuple[str, ...]] = {}
_CHECKED_MAX = 512


def _check_content(raw: bytes, suffix: str, what: str) -> tuple[str, ...]:
    """Check a mesh file's bytes against its format; return the textures it names."""
    if suffix == ".stl":
        _check_stl(raw, what)
        return ()
    if suffix == ".obj":
        _check_obj(raw, what)
        return ()
    return tuple(collada_textures(raw, what))


def _check_stl(raw: bytes, what: str) -> None:
    if len(raw) >= 84 and len(raw) == 84 + 50 * struct.unpack_from("<I", raw, 80)[0]:
        return  # binary STL: header, triangle count, 50 bytes per triangle
    head = raw[:1024].lstrip().lower()
    if head.startswith(b"solid") and b"facet" in raw[:1_000_000].lower():
        return  # ASCII STL
    raise RobotModelError(
        f"{what}: not an STL mesh (neither binary STL, whose size follows its triangle "
        "count, nor ASCII 'solid ... facet')"
    )


def _check_obj(raw: bytes, what: str) -> None:
    try:
        text = raw.decode("utf-8")
    except UnicodeDecodeError:
        raise RobotModelError(f"{what}: not an OBJ mesh (not UTF-8 text)") from None
    statements = 0
    for number, line in enumerate(text.splitlines(), start=1):
        words = line.split(maxsplit=1)
        if not words or words[0].startswith("#"):
            continue
        if words[0] not in _OBJ_KEYWORDS:
            raise RobotModelError(
                f"{what}: not an OBJ mesh (line {number} starts with a word that is no OBJ "
                "statement)"
            )
        statements += 1
    if statements == 0:
        raise RobotModelError(f"{what}: not an OBJ mesh (no statement)")


def collada_textures(raw: bytes, what: str) -> list[str]:
    """The image files a COLLADA document names (``<library_images>`` ``<init_from>``).

    Raises:
        RobotModelError: Not UTF-8 (the replay reads it as UTF-8 text), a
            DOCTYPE or entity, not well-formed, or a root other than
            ``<COLLADA>``.
    """
    try:
        raw.decode("utf-8")
    except UnicodeDecodeError:
        raise RobotModelError(f"{what}: a COLLADA mesh must be UTF-8 text") from None
    root = parse_xml(raw, what)
    if root.tag not in ("COLLADA", f"{_COLLADA_NS}COLLADA"):
        raise RobotModelError(f"{what}: root element is <{root.tag}>, expected <COLLADA>")
    return image_references(root)


def image_references(root: Element) -> list[str]:
    """Text of every ``init_from`` under ``library_images`` (what a viewer loads)."""
    refs = []
    for library in root.iter():
        if library.tag.rsplit("}", 1)[-1] != "library_images":
            continue
        for element in library.iter():
            if element.tag.rsplit("}", 1)[-1] == "init_from":
                refs.append("".join(element.itertext()))
    return refs


def check_texture(ref: str, mesh: Path, roots: Sequence[Path], what: str) -> Path:
    """Check one texture a COLLADA mesh names; return its real path.

    Raises:
        RobotModelError: A URL, surrounding blanks (a viewer would ask for
            another name than the one embedded), a missing file, a file
            outside the robot's folders, or not an image.
    """
    shown = f"{what}: texture {ref!r}"
    if _URL.match(ref.strip()):
        raise RobotModelError(
            f"{shown} is a URL; a replay page embeds its textures and fetches nothing"
        )
    if ref != ref.strip() or not ref:
        raise RobotModelError(f"{shown}: expected a file path without surrounding blanks")
    path = Path(ref)
    if not path.is_absolute():
        path = mesh.parent / path
    real = path.resolve()
    if not inside(real, roots):
        raise RobotModelError(
            f"{shown} resolves to {real}, outside the robot's folders ({_folders(roots)})"
        )
    if not real.is_file():
        raise RobotModelError(f"{shown}: no such file {real}")
    with real.open("rb") as handle:
        head = handle.read(8)
    if not head.startswith(_IMAGE_MAGIC):
        raise RobotModelError(f"{shown}: {real} is not a PNG, JPEG, GIF or BMP image")
    return real
