"""PNG files (ISO/IEC 15948) from an 8-bit RGBA raster, as the package writes its figures.

Every scanline has filter type 0 (none) and the image data is one zlib stream.  The package's
figures are mostly runs of flat colour, which deflate compresses well without a predictor:
at zlib level 3 the six panels of Figure 3 encode in about a third of the CPU of Pillow's
encoder (whose adaptive per-row filter choice costs more than the deflate itself), into files
no larger (docs/performance.md, section 6, measures both).
"""
from __future__ import annotations

import struct
import zlib
from collections.abc import Mapping

import numpy as np

_SIGNATURE = b"\x89PNG\r\n\x1a\n"
_RGB, _RGBA = 2, 6  # colour types of the IHDR chunk
_INCH_M = 0.0254


def _chunk(kind: bytes, data: bytes) -> bytes:
    """Length, type, data and the CRC-32 of type and data."""
    return struct.pack(">I", len(data)) + kind + data + struct.pack(">I", zlib.crc32(kind + data))


def _text(keyword: str, value: str) -> bytes:
    key = keyword.encode("latin-1")
    if not 1 <= len(key) <= 79 or b"\0" in key:
        raise ValueError(f"PNG text keyword {keyword!r}: 1 to 79 Latin-1 characters, no NUL")
    return _chunk(b"tEXt", key + b"\0" + value.encode("latin-1", "replace"))


def encode_png(rgba: np.ndarray, *, level: int = 3, dpi: float | None = None,
               text: Mapping[str, str] | None = None) -> bytes:
    """The PNG file of an image of ``h x w`` pixels, ``rgba[i, j] = (R, G, B, A)``.

    Colour type 2 (RGB, 3 bytes a pixel) if every pixel is opaque (``A = 255``), else 6 (RGBA);
    8 bits a sample, no interlace; scanline ``i`` is the byte 0 (filter none) followed by its
    pixels; IDAT holds ``zlib(level)`` of all scanlines.

    Parameters
    ----------
    rgba : numpy.ndarray
        ``(h, w, 4)`` of ``uint8``, row 0 at the top.
    level : int, optional
        zlib level, 0 (stored) to 9 (default 3).
    dpi : float, optional
        Written as the pixel density (pHYs, pixels per metre, rounded); None: no pHYs chunk.
    text : mapping of str to str, optional
        One tEXt chunk per item (Latin-1; keywords of 1 to 79 characters).

    Returns
    -------
    bytes
        The whole file.

    Raises
    ------
    ValueError
        If ``rgba`` is not ``(h, w, 4)`` uint8 with ``h, w >= 1``, ``level`` is not in 0..9,
        ``dpi`` is not positive and finite, or a keyword is not valid.
    """
    if not (isinstance(rgba, np.ndarray) and rgba.dtype == np.uint8 and rgba.ndim == 3 and rgba.shape[2] == 4
            and rgba.shape[0] >= 1 and rgba.shape[1] >= 1):
        raise ValueError(f"rgba: an (h, w, 4) uint8 array with h, w >= 1 is required, not {_describe(rgba)}")
    if isinstance(level, bool) or not isinstance(level, int) or not 0 <= level <= 9:
        raise ValueError(f"level: a zlib level 0..9 is required, not {level!r}")
    if dpi is not None and not (np.isfinite(dpi) and dpi > 0):
        raise ValueError(f"dpi: a positive finite density is required, not {dpi!r}")
    h, w, _ = rgba.shape
    opaque = bool(np.all(rgba[..., 3] == 255))
    pixels, samples = (rgba[..., :3], 3) if opaque else (rgba, 4)
    lines = np.zeros((h, 1 + w * samples), np.uint8)  # column 0: the filter byte, 0
    lines[:, 1:].reshape(h, w, samples)[...] = pixels
    parts = [_SIGNATURE, _chunk(b"IHDR", struct.pack(">IIBBBBB", w, h, 8, _RGB if opaque else _RGBA, 0, 0, 0))]
    if dpi is not None:
        per_m = int(dpi / _INCH_M + 0.5)
        parts.append(_chunk(b"pHYs", struct.pack(">IIB", per_m, per_m, 1)))
    parts += [_text(k, v) for k, v in (text or {}).items()]
    parts += [_chunk(b"IDAT", zlib.compress(lines.tobytes(), level)), _chunk(b"IEND", b"")]
    return b"".join(parts)


def _describe(a: object) -> str:
    if isinstance(a, np.ndarray):
        return f"shape {a.shape} of {a.dtype}"
    return type(a).__name__
