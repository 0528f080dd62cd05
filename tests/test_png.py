"""The package's PNG encoder, against Pillow's decoder and matplotlib's own PNG files."""
from __future__ import annotations

import io
import struct
import zlib
from pathlib import Path

import matplotlib
import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from hypothesis.extra.numpy import arrays
from PIL import Image

from clgp_casadi import plotting
from clgp_casadi.png import encode_png


def _chunks(data: bytes) -> list[tuple[bytes, bytes]]:
    """Each chunk's type and data, after checking the signature, lengths and CRCs here."""
    assert data[:8] == b"\x89PNG\r\n\x1a\n"
    out, at = [], 8
    while at < len(data):
        (length,) = struct.unpack(">I", data[at:at + 4])
        kind, body = data[at + 4:at + 8], data[at + 8:at + 8 + length]
        (crc,) = struct.unpack(">I", data[at + 8 + length:at + 12 + length])
        assert crc == zlib.crc32(kind + body), kind
        out.append((kind, body))
        at += 12 + length
    assert at == len(data)
    return out


def _decoded(data: bytes) -> Image.Image:
    img = Image.open(io.BytesIO(data))
    img.load()
    return img


@settings(max_examples=60, deadline=None)
@given(arrays(np.uint8, st.tuples(st.integers(1, 9), st.integers(1, 9), st.just(4))), st.integers(0, 9),
       st.booleans())
def test_pillow_decodes_the_pixels_written(rgba: np.ndarray, level: int, opaque: bool) -> None:
    if opaque:
        rgba = rgba.copy()
        rgba[..., 3] = 255
    data = encode_png(rgba, level=level)
    img = _decoded(data)
    assert img.size == (rgba.shape[1], rgba.shape[0])
    opaque_pixels = bool(np.all(rgba[..., 3] == 255))
    assert img.mode == ("RGB" if opaque_pixels else "RGBA")
    np.testing.assert_array_equal(np.asarray(img), rgba[..., :3] if opaque_pixels else rgba)
    kinds = [k for k, _ in _chunks(data)]
    assert kinds == [b"IHDR", b"IDAT", b"IEND"]


def test_density_and_text_chunks() -> None:
    rgba = np.full((3, 5, 4), 255, np.uint8)
    data = encode_png(rgba, dpi=200, text={"Software": "clgp test", "Comment": "two"})
    img = _decoded(data)
    assert img.info["dpi"] == pytest.approx((200, 200), abs=1e-3)
    assert img.info["Software"] == "clgp test" and img.info["Comment"] == "two"
    (phys,) = [body for kind, body in _chunks(data) if kind == b"pHYs"]
    assert struct.unpack(">IIB", phys) == (7874, 7874, 1)  # 200 / 0.0254 m, rounded


@pytest.mark.parametrize(("arg", "value", "match"), [
    ("rgba", np.zeros((2, 2, 3), np.uint8), r"rgba: an \(h, w, 4\) uint8 array .* shape \(2, 2, 3\)"),
    ("rgba", np.zeros((2, 2, 4), np.float64), r"rgba: .* of float64"),
    ("rgba", np.zeros((0, 2, 4), np.uint8), r"rgba: .*h, w >= 1"),
    ("rgba", [[0, 0, 0, 0]], r"rgba: .* not list"),
    ("level", 10, r"level: a zlib level 0\.\.9 is required, not 10"),
    ("level", True, r"level: .* not True"),
    ("dpi", float("nan"), r"dpi: a positive finite density is required, not nan"),
    ("dpi", 0.0, r"dpi: .* not 0\.0"),
    ("text", {"": "x"}, r"PNG text keyword ''"),
    ("text", {"k" * 80: "x"}, r"PNG text keyword"),
])
def test_bad_arguments_are_named(arg: str, value: object, match: str) -> None:
    kwargs: dict[str, object] = {"rgba": np.zeros((2, 2, 4), np.uint8)}
    kwargs[arg] = value
    with pytest.raises(ValueError, match=match):
        encode_png(**kwargs)  # type: ignore[arg-type]


def _figure(size: tuple[float, float], transparent: bool = False) -> matplotlib.figure.Figure:
    fig = plotting.new_figure(figsize=size)
    ax = fig.subplots()
    ax.plot(np.linspace(0, 1, 50), np.sin(np.linspace(0, 6, 50)), label="$x_1$")
    ax.set_title("title")
    ax.legend()
    if transparent:
        fig.patch.set_alpha(0.0)
        ax.patch.set_alpha(0.0)
    return fig


@pytest.mark.parametrize(("size", "transparent"), [((5.2, 4.6), False), ((3.1, 2.3), False), ((2.0, 1.5), True)])
def test_save_figure_has_matplotlibs_pixels(size: tuple[float, float], transparent: bool, tmp_path: Path) -> None:
    """The figure's PNG decodes to the pixels of matplotlib's own PNG of the same figure (the
    sizes include 4.6 in at 200 dpi, 919.99.. px, which matplotlib rounds up)."""
    with plotting.styled():
        fig = _figure(size, transparent)
        ours = plotting.save_figure(fig, tmp_path / "ours.png", "--out")
        fig.savefig(tmp_path / "matplotlib.png")
    mine, theirs = Image.open(ours), Image.open(tmp_path / "matplotlib.png")
    assert mine.info["Software"].startswith(f"Matplotlib {matplotlib.__version__} (Agg), clgp_casadi ")
    assert mine.mode == ("RGBA" if transparent else "RGB") and theirs.mode == "RGBA"
    assert mine.size == theirs.size and mine.info["dpi"] == pytest.approx(theirs.info["dpi"])
    np.testing.assert_array_equal(np.asarray(mine.convert("RGBA")), np.asarray(theirs))


def test_a_tight_bounding_box_is_matplotlibs_png(tmp_path: Path) -> None:
    """With ``savefig.bbox = "tight"`` the raster is not the figure's size: matplotlib writes it."""
    with plotting.styled(), matplotlib.rc_context({"savefig.bbox": "tight"}):
        fig = _figure((4.0, 3.0))
        path = plotting.save_figure(fig, tmp_path / "tight.png", "--out")
        fig.savefig(tmp_path / "matplotlib.png")
    mine, theirs = Image.open(path), Image.open(tmp_path / "matplotlib.png")
    assert mine.info["Software"].startswith("Matplotlib version")
    np.testing.assert_array_equal(np.asarray(mine), np.asarray(theirs))


def test_other_formats_are_matplotlibs(tmp_path: Path) -> None:
    with plotting.styled():
        path = plotting.save_figure(_figure((3.0, 2.0)), tmp_path / "f.svg", "--out")
    assert path.read_text().lstrip().startswith("<?xml")
