"""The 2-D drawing kit of the PNG figures and charts (Pillow): picture sizes, fonts and text, captions,
legends, blank canvases, and PNG files with their ``sixdtg:`` text chunks.

Every PNG carries the text chunks ``sixdtg:format`` (``FIGURE_FORMAT vFIGURE_VERSION``) and
``sixdtg:figure`` (its kind); a 3-D figure also ``sixdtg:camera`` (:func:`save_png`; read back by
:func:`sixdtg.viz.offscreen.read_camera`).
"""

from __future__ import annotations

import functools
import json
from pathlib import Path

from PIL import Image, ImageDraw, ImageFont
from PIL.PngImagePlugin import PngInfo

from sixdtg import format as fmt
from sixdtg.errors import InputError
from sixdtg.fileio import atomic_write
from sixdtg.viz.palette import BACKGROUND, TEXT_COLOR

DEFAULT_SIZE = (960, 720)
MAX_SIZE = 8192


def parse_size(size) -> tuple[int, int]:
    """``(w, h)`` from a pair or a ``"WxH"`` string; InputError unless both are in 16..8192 pixels."""
    if isinstance(size, str):
        parts = size.lower().split("x")
        try:
            w, h = (int(p) for p in parts)
        except ValueError:
            raise InputError(f"size {size!r}: expected WxH in pixels, e.g. 960x720") from None
    else:
        try:
            w, h = (int(v) for v in size)
        except (TypeError, ValueError):
            raise InputError(f"size {size!r}: expected (width, height) in pixels") from None
    if not (16 <= w <= MAX_SIZE and 16 <= h <= MAX_SIZE):
        raise InputError(f"size {w}x{h}: width and height must be in [16, {MAX_SIZE}] pixels")
    return w, h


@functools.lru_cache(maxsize=16)
def load_font(size: int):
    """Pillow's default font at ``size`` pixels (the fixed bitmap font where Pillow lacks FreeType)."""
    try:
        return ImageFont.load_default(size=size)
    except (TypeError, ImportError, OSError):  # Pillow without FreeType: the fixed bitmap font
        return ImageFont.load_default()


def text_size(draw, text: str, font) -> tuple[int, int]:
    """``(width, height)`` in pixels of ``text`` drawn with ``font``."""
    x0, y0, x1, y1 = draw.textbbox((0, 0), text, font=font)
    return x1 - x0, y1 - y0


def caption_rows(size) -> int:
    """Pixel rows of one caption line in a picture of ``size``."""
    return int(round(34 * min(size) / 720))


def draw_legend(img, items, corner: str = "tr", scale: float = 1.0) -> None:
    """Draw a legend box of ``(label, rgb)`` items in a corner of a PIL image."""
    if not items:
        return
    d = ImageDraw.Draw(img)
    font = load_font(max(10, int(round(13 * scale))))
    sw = max(8, int(round(12 * scale)))
    pad, gap = int(6 * scale) + 2, int(4 * scale) + 2
    sizes = [text_size(d, lab, font) for lab, _ in items]
    lh = max(sw, max(h for _, h in sizes)) + gap
    bw = pad * 2 + sw + gap + max(w for w, _ in sizes)
    bh = pad * 2 + lh * len(items) - gap
    W, H = img.size
    x0 = W - bw - 8 if corner[1] == "r" else 8
    y0 = 8 if corner[0] == "t" else H - bh - 8
    d.rectangle([x0, y0, x0 + bw, y0 + bh], fill=(255, 255, 255), outline=(160, 160, 160))
    for i, (lab, rgb) in enumerate(items):
        y = y0 + pad + i * lh
        d.rectangle([x0 + pad, y, x0 + pad + sw, y + sw], fill=tuple(int(c) for c in rgb))
        d.text((x0 + pad + sw + gap, y + sw / 2), lab, fill=TEXT_COLOR, font=font, anchor="lm")


def draw_legend_row(d, items, W: int, ly: float, sw: int, s: float, font) -> None:
    """One centred row of (label, colour) swatches at height ``ly`` (swatch ``sw`` px, scale ``s``)."""
    widths = [sw + 6 + text_size(d, lab, font)[0] + int(16 * s) for lab, _ in items]
    x = (W - sum(widths)) / 2
    for (lab, rgb), w in zip(items, widths, strict=False):
        d.rectangle([x, ly, x + sw, ly + sw], fill=rgb)
        d.text((x + sw + 6, ly + sw / 2), lab, fill=TEXT_COLOR, font=font, anchor="lm")
        x += w


def draw_legend_band(img, items, top: float, rows: int, scale: float) -> None:
    """A legend row centred in the band of ``rows`` pixel rows from ``top`` (under a caption, above the
    picture: it never covers what the figure shows)."""
    d = ImageDraw.Draw(img)
    font = load_font(max(10, int(round(13 * scale))))
    sw = max(8, int(round(12 * scale)))
    draw_legend_row(d, items, img.size[0], top + (rows - sw) / 2, sw, scale, font)


def draw_caption(img, lines, scale: float = 1.0) -> None:
    """Caption lines in the top left corner, outlined in white."""
    d = ImageDraw.Draw(img)
    font = load_font(max(10, int(round(14 * scale))))
    y = 8
    for line in lines:
        d.text((10, y), line, fill=TEXT_COLOR, font=font, stroke_width=2, stroke_fill=(255, 255, 255))
        y += text_size(d, line, font)[1] + 6


def new_canvas(size):
    """``(image, its drawer)``: a blank picture of ``size`` in the background colour."""
    img = Image.new("RGB", size, BACKGROUND)
    return img, ImageDraw.Draw(img)


def vertical_text(text: str, font, box, at=(0, 0)):
    """``text`` written upwards: drawn at ``at`` in a ``box`` (width, height) of background, turned 90 deg
    (an image to paste)."""
    im = Image.new("RGB", box, BACKGROUND)
    ImageDraw.Draw(im).text(at, text, fill=TEXT_COLOR, font=font, anchor="lt")
    return im.rotate(90, expand=True)


def save_png(img, out, kind: str, camera: dict | None = None) -> Path:
    """Write ``img`` to ``out`` (atomically, folders created) with its ``sixdtg:`` text chunks: the figure
    format, the ``kind`` and, for a 3-D figure, its ``camera`` as JSON. Returns the path."""
    out = Path(out)
    if out.parent and not out.parent.exists():
        out.parent.mkdir(parents=True, exist_ok=True)
    info = PngInfo()
    info.add_text("sixdtg:format", f"{fmt.FIGURE_FORMAT} v{fmt.FIGURE_VERSION}")
    info.add_text("sixdtg:figure", kind)
    if camera is not None:
        info.add_text("sixdtg:camera", json.dumps(camera))
    with atomic_write(out, "wb") as fh:
        img.save(fh, format="PNG", pnginfo=info)
    return out
