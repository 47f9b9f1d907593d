"""One style per variant, in every figure and legend (docs/analysis.md, "Styles").

- The paper's eight algorithms have fixed colours, EBP red as the method under study.
- A variant of one of them (its name starts with the algorithm's name and a '-', e.g.
  `ebp-alpha0.05`, `td3-d1`, `td3-noise0.1`) gets a shade of that colour and a dashed or dotted
  line, both derived from its name.
- Any other name (a plug-in, outside curves) gets a colour from a palette, picked by a stable
  hash of the name.
- `analysis.styles` in a config may fix any name's colour and line style.

The style never depends on a name's position in a list, so a variant looks the same in every
figure.
"""
from __future__ import annotations

import colorsys
import hashlib
from dataclasses import dataclass

import matplotlib.colors as mcolors

from .names import ALGO_ORDER

ALGO_COLORS = {"ddpg": "#1f77b4", "td3": "#ff7f0e", "sac": "#2ca02c", "bac": "#9467bd",
               "alh": "#8c564b", "nnpg": "#e377c2", "ebp_ddpg": "#bcbd22", "ebp": "#d62728"}
# colours for other names: distinct from the eight above
PALETTE = ["#17becf", "#7f7f7f", "#393b79", "#637939", "#8c6d31", "#843c39", "#7b4173",
           "#3182bd", "#e6550d", "#31a354", "#756bb1", "#636363", "#000000", "#9c9ede"]
VARIANT_LINES = ["--", "-.", ":", (0, (5, 1)), (0, (3, 1, 1, 1))]
OVERRIDES: dict = {}  # name -> {"color": ..., "linestyle": ...} (analysis.styles of a config)


@dataclass(frozen=True)
class Style:
    color: str
    linestyle: object = "-"


def _digest(name: str) -> int:
    return int(hashlib.sha256(name.encode()).hexdigest()[:8], 16)


def base_algorithm(name: str) -> str | None:
    """The paper's algorithm a variant name belongs to ('ebp-H5' -> 'ebp'), or None."""
    if name in ALGO_COLORS:
        return name
    for algo in sorted(ALGO_ORDER, key=len, reverse=True):
        if name.startswith(f"{algo}-"):
            return algo
    return None


def _shade(color: str, name: str) -> str:
    """A lighter or darker version of `color`, the amount derived from `name`."""
    r, g, b = mcolors.to_rgb(color)
    h, lightness, s = colorsys.rgb_to_hls(r, g, b)
    step = (_digest(name) % 7 - 3) * 0.09  # -0.27 .. +0.27, never 0 for two neighbours alike
    step = step if step else 0.18
    lightness = min(0.85, max(0.15, lightness + step))
    return mcolors.to_hex(colorsys.hls_to_rgb(h, lightness, s))


def style_of(name: str) -> Style:
    """The style of a variant or algorithm name (module docstring)."""
    if name in OVERRIDES:
        o = OVERRIDES[name]
        return Style(o.get("color", style_of_default(name).color), o.get("linestyle", "-"))
    return style_of_default(name)


def style_of_default(name: str) -> Style:
    if name in ALGO_COLORS:
        return Style(ALGO_COLORS[name])
    base = base_algorithm(name)
    if base is not None:
        return Style(_shade(ALGO_COLORS[base], name),
                     VARIANT_LINES[_digest(name) % len(VARIANT_LINES)])
    return Style(PALETTE[_digest(name) % len(PALETTE)])


def set_overrides(styles: dict | None) -> None:
    """Install a config's `analysis.styles` ({name: {color, linestyle}})."""
    OVERRIDES.clear()
    OVERRIDES.update(styles or {})
