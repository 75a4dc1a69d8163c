"""Small robots with COLLADA meshes for the mesh-confinement tests: one textured triangle."""

from __future__ import annotations

import struct
import zlib
from pathlib import Path

_INERTIAL = (
    '<inertial><origin xyz="0 0 0.5"/><mass value="1"/>'
    '<inertia ixx="0.1" ixy="0" ixz="0" iyy="0.1" iyz="0" izz="0.1"/></inertial>'
)
_LIMIT = '<limit lower="-1" upper="1" effort="10" velocity="2"/>'


def collada(texture: str | None = "tex.png", header: str = "", namespace: bool = True) -> str:
    """A one-triangle COLLADA 1.4 document, textured with ``texture`` when given.

    Without ``namespace`` Pinocchio's converter finds no ``library_images``
    (it looks for the namespaced tag) and embeds no texture, while the
    viewer's loader still reads it and fetches the texture.
    """
    image = (
        f'<library_images><image id="img"><init_from>{texture}</init_from></image></library_images>'
        if texture is not None
        else ""
    )
    sampler = (
        '<newparam sid="surf"><surface type="2D"><init_from>img</init_from></surface></newparam>'
        '<newparam sid="samp"><sampler2D><source>surf</source></sampler2D></newparam>'
        '<technique sid="common"><lambert><diffuse><texture texture="samp" texcoord="uv"/>'
        "</diffuse></lambert></technique>"
        if texture is not None
        else '<technique sid="common"><lambert><diffuse><color>0.8 0.2 0.1 1</color>'
        "</diffuse></lambert></technique>"
    )
    xmlns = ' xmlns="http://www.collada.org/2005/11/COLLADASchema"' if namespace else ""
    return (
        '<?xml version="1.0" encoding="utf-8"?>\n'
        f"{header}"
        f'<COLLADA{xmlns} version="1.4.1">'
        '<asset><unit name="meter" meter="1"/><up_axis>Z_UP</up_axis></asset>'
        f"{image}"
        f'<library_effects><effect id="fx"><profile_COMMON>{sampler}</profile_COMMON></effect>'
        "</library_effects>"
        '<library_materials><material id="mat"><instance_effect url="#fx"/></material>'
        "</library_materials>"
        '<library_geometries><geometry id="tri"><mesh>'
        '<source id="pos"><float_array id="pos-a" count="9">0 0 0 0.2 0 0 0 0 0.2</float_array>'
        '<technique_common><accessor source="#pos-a" count="3" stride="3">'
        '<param name="X" type="float"/><param name="Y" type="float"/>'
        '<param name="Z" type="float"/></accessor></technique_common></source>'
        '<source id="uv"><float_array id="uv-a" count="6">0 0 1 0 0 1</float_array>'
        '<technique_common><accessor source="#uv-a" count="3" stride="2">'
        '<param name="S" type="float"/><param name="T" type="float"/></accessor>'
        "</technique_common></source>"
        '<vertices id="v"><input semantic="POSITION" source="#pos"/></vertices>'
        '<triangles material="m" count="1"><input semantic="VERTEX" source="#v" offset="0"/>'
        '<input semantic="TEXCOORD" source="#uv" offset="0" set="0"/><p>0 1 2</p></triangles>'
        "</mesh></geometry></library_geometries>"
        '<library_visual_scenes><visual_scene id="s"><node id="n">'
        '<instance_geometry url="#tri"><bind_material><technique_common>'
        '<instance_material symbol="m" target="#mat"/></technique_common></bind_material>'
        "</instance_geometry></node></visual_scene></library_visual_scenes>"
        '<scene><instance_visual_scene url="#s"/></scene></COLLADA>\n'
    )


def png(width: int = 4, height: int = 4, rgb: tuple[int, int, int] = (200, 30, 30)) -> bytes:
    """A small solid-colour PNG."""

    def chunk(kind: bytes, data: bytes) -> bytes:
        body = kind + data
        return struct.pack(">I", len(data)) + body + struct.pack(">I", zlib.crc32(body))

    row = b"\x00" + bytes(rgb) * width
    return (
        b"\x89PNG\r\n\x1a\n"
        + chunk(b"IHDR", struct.pack(">IIBBBBB", width, height, 8, 2, 0, 0, 0))
        + chunk(b"IDAT", zlib.compress(row * height))
        + chunk(b"IEND", b"")
    )


def urdf_with_mesh(filename: str) -> str:
    """A one-joint arm whose moving link is drawn with the mesh ``filename``."""
    visual = f'<visual><geometry><mesh filename="{filename}"/></geometry></visual>'
    return (
        '<?xml version="1.0"?>\n<robot name="arm"><link name="base"/>'
        f'<link name="l1">{_INERTIAL}{visual}</link>'
        '<joint name="j1" type="revolute"><parent link="base"/><child link="l1"/>'
        f'<origin xyz="0 0 1"/><axis xyz="0 1 0"/>{_LIMIT}</joint></robot>'
    )


def textured_robot(
    folder: Path, texture: str = "tex.png", mesh_text: str | None = None, namespace: bool = True
) -> Path:
    """``folder/arm.urdf`` with ``meshes/tri.dae`` textured by ``meshes/tex.png``; the URDF path."""
    meshes = folder / "meshes"
    meshes.mkdir(parents=True, exist_ok=True)
    (meshes / "tex.png").write_bytes(png())
    (meshes / "tri.dae").write_text(
        collada(texture, namespace=namespace) if mesh_text is None else mesh_text,
        encoding="utf-8",
    )
    urdf = folder / "arm.urdf"
    urdf.write_text(urdf_with_mesh("meshes/tri.dae"), encoding="utf-8")
    return urdf
