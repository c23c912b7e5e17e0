"""Names the appearance flags accept (plain data, light to import: ``--help`` reads it).

The background builders themselves are :data:`sim.demonstrator.background.BACKGROUNDS`
(one per name of :data:`BACKGROUND_KINDS`; a test checks they agree).
"""

from __future__ import annotations

__all__ = ["BACKGROUND_KINDS", "SKIN_TONES", "COLOUR_NAMES"]

# "none" is the old empty look (nothing behind the object); the config's weights say which are drawn.
BACKGROUND_KINDS = ("plain", "clutter", "textured", "none")
SKIN_TONES = {"light": 0.05, "fair": 0.2, "medium": 0.4, "tan": 0.55, "brown": 0.75, "dark": 0.95}
COLOUR_NAMES = {
    "black": (0.08, 0.08, 0.09),
    "white": (0.93, 0.93, 0.92),
    "grey": (0.5, 0.5, 0.52),
    "red": (0.75, 0.12, 0.12),
    "green": (0.15, 0.55, 0.2),
    "blue": (0.15, 0.3, 0.75),
    "navy": (0.1, 0.13, 0.35),
    "yellow": (0.9, 0.8, 0.15),
    "orange": (0.9, 0.45, 0.1),
    "purple": (0.45, 0.2, 0.6),
    "brown": (0.4, 0.26, 0.15),
    "beige": (0.85, 0.78, 0.62),
}
