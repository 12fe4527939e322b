"""The pressure–volume loop as an image, with no plotting library: a numpy rasteriser and a PNG writer.

Blender bundles numpy but not matplotlib, so inside Blender the loop is drawn by
:func:`rasterise` (title, axis names, grid at round values, one thick polyline per cavity, a
marker for the current frame; text from the 5 x 7 font of :mod:`.bitmap_font`) and handed to
``bpy.data.images`` by :mod:`.playback`; :func:`write_png` stores the same pixels with
:mod:`zlib` only. Outside Blender, ``tools/main_job.py`` plots with matplotlib. numpy and the
standard library only.
"""

from __future__ import annotations

import struct
import zlib
from dataclasses import dataclass
from pathlib import Path

import numpy as np
from numpy.typing import NDArray

from .bitmap_font import stamp

# Plot area inside the image (fractions): room for the title, axis names and tick labels.
_LEFT, _RIGHT, _TOP, _BOTTOM = 0.14, 0.96, 0.11, 0.85
KPA_PER_MMHG = 0.133322  # kPa per mmHg (shared/docs physiology.md units line): pictures are in mmHg
_CURVES = (
    np.array([0.80, 0.10, 0.10, 1.0]),  # LV red
    np.array([0.10, 0.30, 0.80, 1.0]),  # RV blue
    np.array([0.85, 0.50, 0.05, 1.0]),  # LA orange
    np.array([0.10, 0.60, 0.30, 1.0]),  # RA green
)
_CURVE = _CURVES[0]
_GRID = np.array([0.87, 0.87, 0.87, 1.0])
_AXIS = np.array([0.0, 0.0, 0.0, 1.0])
_MARKER = np.array([0.0, 0.0, 0.0, 1.0])


def draw_text(
    img: NDArray[np.float32],
    text: str,
    x: float,
    y: float,
    scale: int = 2,
    align: str = "left",
    color: NDArray[np.float64] = _AXIS,
    vertical: bool = False,
) -> None:
    """Stamp ``text`` (5 x 7 font of :mod:`.bitmap_font`) with its top edge at row ``y``."""
    stamp(img, text, x, y, scale=scale, align=align, color=color, vertical=vertical)


def _label(value: float, step: float) -> str:
    decimals = max(0, -int(np.floor(np.log10(step) + 1e-9)))
    return f"{value:.{decimals}f}"


def nice_ticks(lo: float, hi: float, n: int = 5) -> NDArray[np.float64]:
    """Round tick values (1, 2 or 5 times a power of ten) covering [lo, hi]."""
    span = max(hi - lo, 1e-12)
    raw = span / n
    mag = 10.0 ** np.floor(np.log10(raw))
    step = mag * min((m for m in (1.0, 2.0, 5.0, 10.0) if m * mag >= raw), default=10.0)
    return np.arange(np.floor(lo / step), np.ceil(hi / step - 1e-9) + 1) * step


@dataclass(frozen=True)
class PlotFrame:
    """Pixel mapping of a drawn plot: data (V mL, p) to (column, row)."""

    x0: float
    x1: float
    y0: float
    y1: float
    vlo: float
    vhi: float
    plo: float
    phi: float

    def to_px(self, v, p) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
        v, p = np.asarray(v, dtype=np.float64), np.asarray(p, dtype=np.float64)
        return (
            self.x0 + (v - self.vlo) / (self.vhi - self.vlo) * (self.x1 - self.x0),
            self.y0 + (p - self.plo) / (self.phi - self.plo) * (self.y1 - self.y0),
        )


def _disc(radius: float) -> NDArray[np.int64]:
    r = int(np.ceil(radius))
    dy, dx = np.mgrid[-r : r + 1, -r : r + 1]
    keep = dx * dx + dy * dy <= radius * radius + 1e-9
    return np.stack([dy[keep], dx[keep]], axis=1)


def _polyline(img, px, py, thickness, color) -> None:
    """A thick polyline: discs stamped at half-pixel steps along every segment (cost ~ length)."""
    pts = np.stack([px, py], axis=1)
    if pts.shape[0] > 1:
        seg = np.diff(pts, axis=0)
        n = np.maximum(1, np.ceil(np.hypot(seg[:, 0], seg[:, 1]) * 2)).astype(int)
        idx = np.repeat(np.arange(seg.shape[0]), n)
        frac = np.concatenate([np.arange(k) / k for k in n])
        samples = np.vstack([pts[:-1][idx] + frac[:, None] * seg[idx], pts[-1:]])
    else:
        samples = pts
    _stamp_points(img, samples, thickness / 2, color)


def _stamp_points(img, pts, radius, color) -> None:
    off = _disc(radius)
    r = np.round(pts[:, 1] - 0.5).astype(int)[:, None] + off[None, :, 0]
    c = np.round(pts[:, 0] - 0.5).astype(int)[:, None] + off[None, :, 1]
    ok = (r >= 0) & (r < img.shape[0]) & (c >= 0) & (c < img.shape[1])
    img[r[ok], c[ok]] = color


def rasterise(
    volumes: NDArray[np.float64],
    pressures: NDArray[np.float64],
    width: int = 800,
    height: int = 600,
    thickness: float = 3.0,
    *,
    title: str = "Pressure-volume loop",
    xlabel: str = "Cavity volume (mL)",
    ylabel: str = "Pressure (mmHg)",
    curves: list[tuple[NDArray[np.float64], NDArray[np.float64]]] | None = None,
    labels: list[str] | None = None,
    marker: tuple[float, float] | None = None,
    with_frame: bool = False,
):
    """RGBA pixels (height, width, 4), row 0 at the top, of pressure (y) against volume (x).

    Title, axis names with units, a grid at round values with tick labels, each curve as a thick
    polyline (one colour per cavity, a legend when ``labels`` are given), and an optional marker
    (the current frame's state). ``curves`` adds further (volumes, pressures) pairs to the first.
    With ``with_frame`` the :class:`PlotFrame` comes back too, for :func:`draw_marker`.
    """
    all_curves = [(volumes, pressures), *(curves or [])]
    clean = []
    for v, p in all_curves:
        v = np.asarray(v, dtype=np.float64).reshape(-1)
        p = np.asarray(p, dtype=np.float64).reshape(-1)
        if v.shape != p.shape or v.size == 0 or not (np.all(np.isfinite(v)) and np.all(np.isfinite(p))):
            raise ValueError("volumes and pressures must be finite arrays of the same non-zero length")
        clean.append((v, p))
    V = np.concatenate([c[0] for c in clean])
    P = np.concatenate([c[1] for c in clean])
    img = np.ones((height, width, 4), dtype=np.float32)
    scale = max(1, round(min(width, height) / 300))
    x0, x1 = _LEFT * width, _RIGHT * width
    y0, y1 = _BOTTOM * height, _TOP * height  # y grows downwards in rows
    vt, pt = nice_ticks(V.min(), V.max()), nice_ticks(min(P.min(), 0.0), P.max())
    frame = PlotFrame(x0, x1, y0, y1, vt[0], max(vt[-1], vt[0] + 1e-12), pt[0], max(pt[-1], pt[0] + 1e-12))
    for tv in vt:
        img[int(y1) : int(y0) + 1, round(float(frame.to_px(tv, frame.plo)[0]))] = _GRID
    for tp in pt:
        img[round(float(frame.to_px(frame.vlo, tp)[1])), int(x0) : int(x1) + 1] = _GRID
    img[int(y1) : int(y0) + 1, int(x0) : int(x0) + scale] = _AXIS
    img[int(y0) : int(y0) + scale, int(x0) : int(x1) + 1] = _AXIS
    vstep = vt[1] - vt[0] if vt.size > 1 else 1.0
    pstep = pt[1] - pt[0] if pt.size > 1 else 1.0
    for tv in vt:
        draw_text(
            img,
            _label(tv, vstep),
            float(frame.to_px(tv, frame.plo)[0]),
            y0 + 4 * scale,
            scale=scale,
            align="center",
        )
    for tp in pt:
        draw_text(
            img,
            _label(tp, pstep),
            x0 - 4 * scale,
            float(frame.to_px(frame.vlo, tp)[1]) - 3.5 * scale,
            scale=scale,
            align="right",
        )
    draw_text(img, xlabel, (x0 + x1) / 2, y0 + 14 * scale, scale=scale, align="center")
    draw_text(img, ylabel, 2 * scale, (y0 + y1) / 2, scale=scale, align="center", vertical=True)
    draw_text(img, title, width / 2, 2 * scale, scale=scale + 1, align="center")
    for i, (v, p) in enumerate(clean):
        colour = _CURVES[i % len(_CURVES)]
        px, py = frame.to_px(v, p)
        _polyline(img, px, py, thickness, colour)
    for i, name in enumerate(labels or []):
        colour = _CURVES[i % len(_CURVES)]
        ly = y1 + (4 + 11 * i) * scale
        img[int(ly + 3 * scale) : int(ly + 4 * scale), int(x1 - 60 * scale) : int(x1 - 48 * scale)] = colour
        draw_text(img, name, x1 - 45 * scale, ly, scale=scale, color=colour)
    if marker is not None:
        draw_marker(img, frame, *marker, radius=3.0 * thickness)
    return (img, frame) if with_frame else img


def draw_marker(
    img: NDArray[np.float32], frame: PlotFrame, volume_ml: float, pressure: float, radius: float = 8.0
) -> None:
    """A ring (black) around the state at (volume, pressure): the current frame on the loop."""
    cx, cy = frame.to_px(volume_ml, pressure)
    ring = _disc(radius)
    inner = (ring**2).sum(axis=1) > (radius - 2.5) ** 2
    pts = np.stack([np.full(int(inner.sum()), float(cx)), np.full(int(inner.sum()), float(cy))], 1)
    r = np.round(pts[:, 1] - 0.5).astype(int) + ring[inner, 0]
    c = np.round(pts[:, 0] - 0.5).astype(int) + ring[inner, 1]
    ok = (r >= 0) & (r < img.shape[0]) & (c >= 0) & (c < img.shape[1])
    img[r[ok], c[ok]] = _MARKER


def write_png(path: str | Path, rgba: NDArray[np.float32]) -> Path:
    """Write RGBA floats in [0, 1] (height, width, 4), row 0 at the top, as an 8-bit PNG."""
    data = (np.clip(rgba, 0.0, 1.0) * 255.0 + 0.5).astype(np.uint8)
    h, w = data.shape[:2]
    raw = b"".join(b"\x00" + data[r].tobytes() for r in range(h))  # filter type 0 per row

    def chunk(tag: bytes, body: bytes) -> bytes:
        return (
            struct.pack(">I", len(body)) + tag + body + struct.pack(">I", zlib.crc32(tag + body) & 0xFFFFFFFF)
        )

    png = b"\x89PNG\r\n\x1a\n" + chunk(b"IHDR", struct.pack(">IIBBBBB", w, h, 8, 6, 0, 0, 0))
    png += chunk(b"IDAT", zlib.compress(raw, 6)) + chunk(b"IEND", b"")
    p = Path(path)
    p.write_bytes(png)
    return p
