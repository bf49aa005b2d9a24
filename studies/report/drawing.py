"""Shared drawing helpers: palette PNGs without metadata (an unchanged figure gives the same bytes), ticks, legends."""

from __future__ import annotations

import io
import math

from matplotlib.lines import Line2D
from matplotlib.ticker import LogFormatter, LogLocator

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


#: Mantissas labelled on a log axis spanning at most this many decades (None: every tick; beyond: powers of ten).
LOG_LABELS = ((0.6, None), (1.3, (1, 2, 3, 5)), (2.6, (1, 2, 5)), (math.inf, (1,)))


class PlainLogFormatter(LogFormatter):
    """Tick labels of a log axis as plain numbers (``0.002``, ``30``), minor ticks labelled on a short axis.

    A tick ``m * 10^k`` is labelled when its mantissa ``m`` is among those
    :data:`LOG_LABELS` gives for the number of decades the axis spans now
    (read at each draw; every tick within a fraction of a decade), so an
    axis spanning 1e-3..1e-2 reads 0.001, 0.002, 0.003, 0.005, 0.01, never
    a single label.
    """

    def __init__(self):
        super().__init__(base=10.0, labelOnlyBase=False)

    def __call__(self, x, pos=None):
        if not (x > 0 and math.isfinite(x)):
            return ""
        lo, hi = sorted(abs(v) for v in self.axis.get_view_interval())
        decades = math.log10(hi / lo) if lo > 0 else math.inf
        mantissas = next(m for span, m in LOG_LABELS if decades <= span)
        if mantissas is None:  # a fraction of a decade: the locator's few ticks (plain steps if it fell back)
            return f"{x:g}"
        exponent = math.floor(math.log10(x) + 1e-9)
        m = x / 10.0**exponent
        return f"{x:g}" if any(abs(m - k) < 1e-6 * k for k in mantissas) else ""


def g_formatter(axis):
    """Decade and minor ticks on a log axis (:class:`matplotlib.ticker.LogLocator`), labelled as plain numbers.

    Every log axis of the report's figures goes through here: the labels are
    :class:`PlainLogFormatter`'s, on the majors and the minors alike.
    """
    axis.set_major_locator(LogLocator(base=10.0))
    axis.set_minor_locator(LogLocator(base=10.0, subs=tuple(range(2, 10)), numticks=100))
    axis.set_major_formatter(PlainLogFormatter())
    axis.set_minor_formatter(PlainLogFormatter())


def variant_handles(res, variants):
    """Legend handles of ``variants``: each one's colour and hollow marker."""
    return [
        Line2D([], [], color=res.colours[v], marker=res.markers[v], mfc="none", mew=1.2, lw=1.5, ms=6, label=v)
        for v in variants
    ]
