"""A minimal PNG encoder for opaque RGB pixels (the figures' canvases).

The figures are mostly flat colour, so zlib alone, over rows with no PNG
filter, packs them to within a few per cent of an encoder that tries every
filter on every row, in a third of the time.
"""

from __future__ import annotations

import struct
import zlib

import numpy as np

#: The eight bytes every PNG file starts with.
SIGNATURE = b"\x89PNG\r\n\x1a\n"
#: Metres per inch: PNG states its resolution in pixels per metre.
_INCH = 0.0254


def _chunk(kind: bytes, data: bytes) -> bytes:
    return struct.pack(">I", len(data)) + kind + data + struct.pack(">I", zlib.crc32(kind + data))


def encode_rgb(pixels: np.ndarray, *, dpi: float | None = None, level: int = 3) -> bytes:
    """PNG bytes of an RGB or RGBA image, written as 8-bit RGB (alpha dropped).

    Args:
        pixels: uint8 array of shape (height, width, 3 or 4), rows from the top.
        dpi: Resolution to record in the file [dots per inch]; None records none.
        level: zlib compression level, 0-9.

    Returns:
        The file's bytes.

    Raises:
        ValueError: ``pixels`` not uint8 of shape (height, width, 3 or 4).
    """
    if pixels.dtype != np.uint8 or pixels.ndim != 3 or pixels.shape[2] not in (3, 4):
        raise ValueError(
            f"pixels: expected uint8 of shape (height, width, 3 or 4), got {pixels.dtype} "
            f"{pixels.shape}"
        )
    height, width = pixels.shape[:2]
    rows = np.empty((height, 1 + 3 * width), dtype=np.uint8)
    rows[:, 0] = 0  # filter type None on every row
    rgb = rows[:, 1:].reshape(height, width, 3)
    for channel in range(3):  # one channel at a time: twice as fast as all three at once
        rgb[:, :, channel] = pixels[:, :, channel]
    header = struct.pack(">IIBBBBB", width, height, 8, 2, 0, 0, 0)  # 8-bit RGB
    chunks = [SIGNATURE, _chunk(b"IHDR", header)]
    if dpi is not None:
        per_metre = round(dpi / _INCH)
        chunks.append(_chunk(b"pHYs", struct.pack(">IIB", per_metre, per_metre, 1)))
    chunks += [_chunk(b"IDAT", zlib.compress(rows.data, level)), _chunk(b"IEND", b"")]
    return b"".join(chunks)
