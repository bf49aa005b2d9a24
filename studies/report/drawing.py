"""Shared drawing helpers: palette PNGs without metadata (an unchanged figure gives the same bytes), ticks, legends."""

from __future__ import annotations

import io

from matplotlib.lines import Line2D
from matplotlib.ticker import FuncFormatter, NullFormatter

#: Resolution of the report's figures.
DPI = 100


def save_png(fig, path, dpi=DPI):
    """Save ``fig`` (a :class:`matplotlib.figure.Figure`) as a palette PNG without metadata.

    The figure is rendered by matplotlib's Agg canvas whatever backend is
    active (``savefig`` of a PNG picks it), so no backend is switched.
    """
    from PIL import Image

    buf = io.BytesIO()
    fig.savefig(buf, format="png", dpi=dpi, metadata={"Software": None})
    buf.seek(0)
    with Image.open(buf) as im:
        pal = im.convert("RGB").quantize(colors=256, method=Image.Quantize.MEDIANCUT, dither=Image.Dither.NONE)
        pal.save(path, optimize=True)


def g_formatter(axis):
    """Plain numbers (``2``, ``0.5``) on a log axis instead of powers of ten."""
    f = FuncFormatter(lambda v, _: f"{v:g}")
    axis.set_major_formatter(f)
    lo, hi = axis.get_view_interval()
    axis.set_minor_formatter(f if lo > 0 and hi / lo < 5 else NullFormatter())


def variant_handles(res, variants):
    """Legend handles of ``variants``: each one's colour and hollow marker."""
    return [
        Line2D([], [], color=res.colours[v], marker=res.markers[v], mfc="none", mew=1.2, lw=1.5, ms=6, label=v)
        for v in variants
    ]
