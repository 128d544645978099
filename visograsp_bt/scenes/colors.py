"""CSS colour names used by scene files, and the reverse lookup from an RGB triple to the nearest name."""

from __future__ import annotations

import numpy as np

CSS_COLORS_HEX: dict[str, str] = {
    "black": "#000000",
    "white": "#ffffff",
    "gray": "#808080",
    "grey": "#808080",
    "silver": "#c0c0c0",
    "darkgray": "#a9a9a9",
    "lightgray": "#d3d3d3",
    "dimgray": "#696969",
    "red": "#ff0000",
    "darkred": "#8b0000",
    "crimson": "#dc143c",
    "firebrick": "#b22222",
    "tomato": "#ff6347",
    "salmon": "#fa8072",
    "pink": "#ffc0cb",
    "hotpink": "#ff69b4",
    "magenta": "#ff00ff",
    "orange": "#ffa500",
    "darkorange": "#ff8c00",
    "coral": "#ff7f50",
    "gold": "#ffd700",
    "goldenrod": "#daa520",
    "yellow": "#ffff00",
    "khaki": "#f0e68c",
    "lightyellow": "#ffffe0",
    "beige": "#f5f5dc",
    "wheat": "#f5deb3",
    "tan": "#d2b48c",
    "burlywood": "#deb887",
    "peru": "#cd853f",
    "chocolate": "#d2691e",
    "sienna": "#a0522d",
    "saddlebrown": "#8b4513",
    "brown": "#a52a2a",
    "maroon": "#800000",
    "olive": "#808000",
    "yellowgreen": "#9acd32",
    "greenyellow": "#adff2f",
    "chartreuse": "#7fff00",
    "lime": "#00ff00",
    "limegreen": "#32cd32",
    "lightgreen": "#90ee90",
    "green": "#008000",
    "forestgreen": "#228b22",
    "darkgreen": "#006400",
    "seagreen": "#2e8b57",
    "olivedrab": "#6b8e23",
    "teal": "#008080",
    "cyan": "#00ffff",
    "turquoise": "#40e0d0",
    "lightblue": "#add8e6",
    "skyblue": "#87ceeb",
    "steelblue": "#4682b4",
    "dodgerblue": "#1e90ff",
    "royalblue": "#4169e1",
    "blue": "#0000ff",
    "mediumblue": "#0000cd",
    "navy": "#000080",
    "indigo": "#4b0082",
    "purple": "#800080",
    "darkviolet": "#9400d3",
    "violet": "#ee82ee",
    "orchid": "#da70d6",
    "plum": "#dda0dd",
    "lavender": "#e6e6fa",
}
"""A subset of the CSS Color Module Level 4 named colours (names lower case, no spaces)."""


def _hex_to_rgb(code: str) -> tuple[float, float, float]:
    return (int(code[1:3], 16) / 255.0, int(code[3:5], 16) / 255.0, int(code[5:7], 16) / 255.0)


CSS_COLORS: dict[str, tuple[float, float, float]] = {
    name: _hex_to_rgb(code) for name, code in CSS_COLORS_HEX.items()
}
"""CSS colour name -> (r, g, b) in 0..1."""


def normalize_color_name(name: str) -> str:
    """Table key of a user-written name: lower case, no spaces or hyphens ("Dark Red" -> "darkred")."""
    return name.lower().replace(" ", "").replace("-", "").replace("_", "")


def css_rgb(name: str) -> tuple[float, float, float] | None:
    """RGB of a CSS colour name, or None when the name is not in :data:`CSS_COLORS`."""
    return CSS_COLORS.get(normalize_color_name(name))


def nearest_color_name(rgb: tuple[float, float, float]) -> str:
    """The CSS name closest to an RGB triple (Euclidean distance in RGB), e.g. for detector metadata."""
    names = list(CSS_COLORS)
    table = np.array([CSS_COLORS[n] for n in names])
    return names[int(np.argmin(np.linalg.norm(table - np.asarray(rgb, dtype=float), axis=1)))]
