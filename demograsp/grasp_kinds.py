"""The kinds of grasp a person demonstrates, defined once (names and what they mean).

The demonstrator poses a hand for each kind, the teacher estimates the kind from the
fitted hand's geometry, the library stores it with every grasp. Light: no imports.
"""

from __future__ import annotations

__all__ = ["GRASP_KINDS", "GRASP_KIND_HELP"]

GRASP_KINDS = ("side", "top")

GRASP_KIND_HELP = {
    "side": "palm against the object's side, thumb up, wrapping its narrow width",
    "top": "hand from above, fingers and thumb down either side of its narrow width",
}
