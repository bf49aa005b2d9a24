"""The report's colours: a fixed one per built-in strategy, distinct ones for the rest, checked in CIE Lab.

Every figure of a report draws a variant in the same colour (``res.colours``).
A built-in strategy keeps its colour in every report
(:data:`STRATEGY_COLOURS`); any other strategy (a plugin) gets one from
:data:`PLUGIN_PALETTE`, which holds no colour near a built-in's, starting
from a stable hash of its name.  A strategy's further variants are shades
of its colour.  Every colour given is at least :data:`MIN_DELTA_E` (CIE76
colour difference in CIE Lab, D65 white) from every other colour of the
report and from black (the limits and held bars), whenever the candidates
allow it.
"""

from __future__ import annotations

import functools
import math
import zlib

from matplotlib.colors import to_rgb

#: One colour per built-in strategy, the same in every report (pairwise at least MIN_DELTA_E apart).
STRATEGY_COLOURS = {
    "none": "#7f7f7f",
    "seed": "#d62728",
    "row-drop": "#ff7f0e",
    "wls": "#2ca02c",
    "qp": "#1f77b4",
    "lex": "#8c564b",
    "sns": "#e377c2",
    "mpc": "#9467bd",
}
#: Least CIE76 difference between two colours of one report (the built-ins' closest pair, sns/mpc, is 27.7).
MIN_DELTA_E = 25.0
#: Colours the variants keep away from: black draws the torque limits and the held bars.
RESERVED = ("#000000",)
#: Shades tried in turn for a strategy's variants: mixed towards black (< 0) or white (> 0).
SHADES = (0.0, -0.35, 0.35, -0.6, 0.6, -0.2, 0.2, -0.5, 0.5)
_CANDIDATES = (
    "#17becf", "#bcbd22", "#000080", "#ff1493", "#008080", "#800000", "#e7ba52", "#4b0082",
    "#637939", "#393b79", "#8c6d31", "#00ced1", "#808000", "#7b4173", "#2f4f4f", "#ffd700",
    "#9c9ede", "#b5cf6b", "#fdae6b", "#e7969c",
)  # fmt: skip


def srgb_to_lab(colour):
    """CIE Lab (D65 white) of a colour.

    Parameters
    ----------
    colour : str or tuple
        Any matplotlib colour (``"#rrggbb"``, a name, an RGB tuple in 0..1).

    Returns
    -------
    tuple of float
        ``(L, a, b)``: lightness 0..100 and the two opponent axes.
    """
    if isinstance(colour, (str, tuple)):  # hashable: remembered (a report's colour choice compares ~1e5 pairs)
        return _remembered_lab(colour)
    return _lab(to_rgb(colour))


@functools.lru_cache(maxsize=4096)
def _remembered_lab(colour):
    """:func:`_lab` of a hashable matplotlib colour, remembered."""
    return _lab(to_rgb(colour))


def _lab(rgb):
    """:func:`srgb_to_lab` of an RGB triple in 0..1."""
    lin = [c / 12.92 if c <= 0.04045 else ((c + 0.055) / 1.055) ** 2.4 for c in rgb]
    xyz = (
        (0.4124564 * lin[0] + 0.3575761 * lin[1] + 0.1804375 * lin[2]) / 0.95047,
        0.2126729 * lin[0] + 0.7151522 * lin[1] + 0.0721750 * lin[2],
        (0.0193339 * lin[0] + 0.1191920 * lin[1] + 0.9503041 * lin[2]) / 1.08883,
    )
    eps = (6 / 29) ** 3
    fx, fy, fz = (t ** (1 / 3) if t > eps else t / (3 * (6 / 29) ** 2) + 4 / 29 for t in xyz)
    return 116 * fy - 16, 500 * (fx - fy), 200 * (fy - fz)


def delta_e(c1, c2):
    """CIE76 colour difference (Euclidean distance in CIE Lab) of two matplotlib colours."""
    return math.dist(srgb_to_lab(c1), srgb_to_lab(c2))


def min_delta_e(colours):
    """Least :func:`delta_e` over the pairs of ``colours`` (inf for fewer than two)."""
    cs = list(colours)
    return min((delta_e(a, b) for i, a in enumerate(cs) for b in cs[i + 1 :]), default=math.inf)


def _far(colour, others, limit=MIN_DELTA_E):
    return all(delta_e(colour, o) >= limit for o in others)


def _palette():
    """The candidates at least MIN_DELTA_E from every built-in, black and each other, in order."""
    kept = []
    for c in _CANDIDATES:
        if _far(c, [*STRATEGY_COLOURS.values(), *RESERVED, *kept]):
            kept.append(c)
    return tuple(kept)


#: Colours of the strategies that are not built in (a plugin): none within MIN_DELTA_E of a built-in's.
PLUGIN_PALETTE = _palette()


def shade(colour, amount):
    """``colour`` (``#rrggbb``) mixed towards white (``amount`` > 0) or black (< 0) by ``|amount|``."""
    rgb = [int(colour[i : i + 2], 16) for i in (1, 3, 5)]
    target = 255 if amount > 0 else 0
    return "#" + "".join(f"{round(c + abs(amount) * (target - c)):02x}" for c in rgb)


def strategy_colour(name):
    """The colour (``#rrggbb``) of a strategy alone in a report: its fixed one, or its palette entry by name."""
    if name in STRATEGY_COLOURS:
        return STRATEGY_COLOURS[name]
    return PLUGIN_PALETTE[zlib.crc32(name.encode()) % len(PLUGIN_PALETTE)]


def _plugin_bases(name):
    """A plugin's palette colours in the order tried: from its hash's entry on, round the palette."""
    k = zlib.crc32(name.encode()) % len(PLUGIN_PALETTE)
    return PLUGIN_PALETTE[k:] + PLUGIN_PALETTE[:k]


def _pick(candidates, taken):
    """The first candidate far enough from ``taken`` (and black); else the one farthest from its nearest."""
    others = [srgb_to_lab(o) for o in (*taken, *RESERVED)]

    def nearest(c):
        lab = srgb_to_lab(c)
        return min(math.dist(lab, o) for o in others)

    for c in candidates:
        if nearest(c) >= MIN_DELTA_E:
            return c
    return max(candidates, key=nearest)


def variant_colours(runs, variants):
    """``{variant: colour}`` for a report: distinct, stable, the built-ins' fixed colours kept.

    Parameters
    ----------
    runs : pandas.DataFrame
        With ``variant`` and ``strategy`` columns.
    variants : sequence of str
        The report's variants, in report order.

    Notes
    -----
    The first variant of each built-in strategy gets the strategy's colour.
    Then, in report order, a plugin's first variant gets the first colour of
    :func:`_plugin_bases` at least :data:`MIN_DELTA_E` from the colours
    given so far, and every further variant of a strategy the first of its
    :data:`SHADES` that is (else the first such palette colour); a variant
    no candidate suits gets the candidate farthest from its nearest colour.
    """
    strategy = runs.drop_duplicates("variant").set_index("variant")["strategy"]
    names = {v: str(strategy.get(v, v)) for v in variants}
    out, base = {}, {}
    for v in variants:  # built-ins first: their colours never move
        if names[v] in STRATEGY_COLOURS and names[v] not in base:
            out[v] = base[names[v]] = STRATEGY_COLOURS[names[v]]
    for v in variants:
        if v in out:
            continue
        name = names[v]
        if name in base:
            out[v] = _pick([shade(base[name], a) for a in SHADES[1:]] + list(PLUGIN_PALETTE), out.values())
        else:
            out[v] = base[name] = _pick(list(_plugin_bases(name)), out.values())
    return {v: out[v] for v in variants}
