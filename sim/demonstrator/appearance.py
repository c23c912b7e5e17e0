"""How a simulated demonstration looks: the hand's size, skin and sleeve, the light and the background.

By default everything is drawn from the recording's seed (:func:`draw_appearance`), so no
two demonstrations need look alike and a teacher cannot be fitted to one hand and one
look. :class:`AppearanceChoice` fixes any part of it (the ``record-demo`` flags
``--hand-length``, ``--finger-lengths``, ``--skin``, ``--sleeve``, ``--light``,
``--shadow``, ``--background``, ``--classic-look``). What was drawn goes into the
ground truth (``gt/info.json`` ``appearance``), never into meta.json: the teacher is not told.
"""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass, replace

import numpy as np

from demograsp.errors import InputError
from demograsp.hand import ADULT_HAND, FINGER_NAMES, SKIN_RGBA, HandGeometry, hand_length_m
from sim.config import AppearanceConfig
from sim.demonstrator.looks import BACKGROUND_KINDS, COLOUR_NAMES, SKIN_TONES

__all__ = [
    "Appearance",
    "AppearanceChoice",
    "BACKGROUND_KINDS",
    "SKIN_TONES",
    "COLOUR_NAMES",
    "draw_appearance",
    "classic_appearance",
    "appearance_rng",
    "parse_skin",
    "skin_rgba",
    "parse_colour",
    "parse_light",
    "parse_finger_lengths",
]

_APPEARANCE_STREAM = 1  # the seed's sub-stream for appearance, apart from trajectory and noise


@dataclass(frozen=True)
class Appearance:
    """Everything drawn about how one demonstration looks.

    Attributes:
        hand_length_m: wrist to the middle fingertip, fingers straight.
        finger_length: per finger, its segment lengths relative to the scaled adult hand's.
        skin_tone: 0 lightest .. 1 darkest (of the config's palette).
        skin_rgba: the hand's colour.
        sleeve_rgba: the forearm's colour; None = a bare forearm (skin).
        light_direction: TinyRenderer's light direction, world frame (unit).
        light_color: RGB of the light.
        light_ambient, light_diffuse, light_specular: TinyRenderer's coefficients.
        shadow: rendered with shadows.
        background: one of :data:`BACKGROUND_KINDS`.
        background_seed: seeds the background's layout, colours and textures.
    """

    hand_length_m: float
    finger_length: dict[str, float]
    skin_tone: float
    skin_rgba: tuple[float, float, float, float]
    sleeve_rgba: tuple[float, float, float, float] | None
    light_direction: tuple[float, float, float]
    light_color: tuple[float, float, float]
    light_ambient: float
    light_diffuse: float
    light_specular: float
    shadow: bool
    background: str
    background_seed: int

    def hand_geometry(self, base: HandGeometry = ADULT_HAND) -> HandGeometry:
        """The hand: ``base`` with these finger proportions, scaled to ``hand_length_m``."""
        proportioned = base.scaled(1.0, self.finger_length)
        return base.scaled(self.hand_length_m / hand_length_m(proportioned), self.finger_length)

    def light(self) -> dict:
        """Keyword arguments of :func:`sim.world.render.render` for this light."""
        return {
            "light_direction": self.light_direction,
            "light_color": self.light_color,
            "light_ambient": self.light_ambient,
            "light_diffuse": self.light_diffuse,
            "light_specular": self.light_specular,
            "shadow": self.shadow,
        }

    def to_dict(self) -> dict:
        return asdict(self)


@dataclass(frozen=True)
class AppearanceChoice:
    """Parts of the appearance fixed by the user; None = drawn from the seed.

    Attributes:
        classic: start from the fixed look of earlier builds (adult hand, one skin colour,
            bare forearm, PyBullet's default light, no background) instead of a drawn one.
        hand_length_m, finger_length, skin_tone, sleeve_rgba, background: as in :class:`Appearance`.
        bare_forearm: no sleeve (overrides ``sleeve_rgba``).
        light_direction: fixes the light's direction; ``light_strength`` its diffuse coefficient.
        shadow: fixes shadows on or off.
    """

    classic: bool = False
    hand_length_m: float | None = None
    finger_length: dict[str, float] | None = None
    skin_tone: float | None = None
    sleeve_rgba: tuple[float, float, float, float] | None = None
    bare_forearm: bool = False
    light_direction: tuple[float, float, float] | None = None
    light_strength: float | None = None
    shadow: bool | None = None
    background: str | None = None

    def validate(self, config: AppearanceConfig = AppearanceConfig()) -> None:
        """Raises InputError (naming the flag) for a value no demonstration can have."""
        lo, hi = config.hand_length_allowed_m
        if self.hand_length_m is not None and not lo <= self.hand_length_m <= hi:
            raise InputError(f"--hand-length {self.hand_length_m}: must be {lo}-{hi} m (wrist to middle fingertip)")
        if self.skin_tone is not None and not 0.0 <= self.skin_tone <= 1.0:
            raise InputError(f"--skin {self.skin_tone}: a tone must be 0 (lightest) to 1 (darkest)")
        if self.background is not None and self.background not in BACKGROUND_KINDS:
            raise InputError(f"--background {self.background!r}: choose one of {', '.join(BACKGROUND_KINDS)}")
        if self.light_strength is not None and not 0.0 <= self.light_strength <= 2.0:
            raise InputError(f"--light strength {self.light_strength}: must be 0-2 (the diffuse coefficient)")
        if self.finger_length is not None:
            unknown = sorted(set(self.finger_length) - set(FINGER_NAMES))
            if unknown or not all(0.7 <= v <= 1.3 for v in self.finger_length.values()):
                raise InputError(
                    f"--finger-lengths {self.finger_length}: five factors 0.7-1.3 for {', '.join(FINGER_NAMES)}"
                )


def appearance_rng(seed: int) -> np.random.Generator:
    """The generator of a seed's appearance: a sub-stream, so the trajectory and noise of a seed
    do not depend on what is drawn or fixed here.
    """
    return np.random.default_rng(np.random.SeedSequence(seed, spawn_key=(_APPEARANCE_STREAM,)))


def skin_rgba(tone: float, palette) -> tuple[float, float, float, float]:
    """The colour of skin ``tone`` (0 lightest .. 1 darkest), mixed between the palette's neighbours."""
    colours = np.asarray(palette, dtype=float)
    x = float(np.clip(tone, 0.0, 1.0)) * (len(colours) - 1)
    k = min(int(x), len(colours) - 2)
    rgb = colours[k] * (1.0 - (x - k)) + colours[k + 1] * (x - k)
    return (*map(float, np.round(rgb, 4)), 1.0)


def _unit(v) -> tuple[float, float, float]:
    a = np.asarray(v, dtype=float)
    n = float(np.linalg.norm(a))
    if n < 1e-9:
        raise InputError(f"--light {tuple(v)}: the direction must not be zero")
    return tuple(float(x) for x in np.round(a / n, 5))


def classic_appearance(light_direction=(0.4, -0.3, 1.0), background: str = "none") -> Appearance:
    """The fixed look of earlier builds: adult hand, one skin colour, bare forearm, default light."""
    return Appearance(
        hand_length_m=hand_length_m(ADULT_HAND),
        finger_length={f: 1.0 for f in FINGER_NAMES},
        skin_tone=0.3,
        skin_rgba=tuple(SKIN_RGBA),
        sleeve_rgba=None,
        light_direction=tuple(float(v) for v in light_direction),
        light_color=(1.0, 1.0, 1.0),
        light_ambient=0.6,
        light_diffuse=0.35,
        light_specular=0.05,
        shadow=False,
        background=background,
        background_seed=0,
    )


def draw_appearance(
    seed: int,
    choice: AppearanceChoice = AppearanceChoice(),
    config: AppearanceConfig = AppearanceConfig(),
    classic_light_direction=(0.4, -0.3, 1.0),
) -> Appearance:
    """Draw the appearance of seed ``seed``, then apply what ``choice`` fixes.

    Every value is drawn in the same order whatever is fixed, so fixing one part leaves the
    others as the seed drew them.

    Raises:
        InputError: a fixed value out of range.
    """
    choice.validate(config)
    rng = appearance_rng(seed)
    length = float(rng.uniform(*config.hand_length_m))
    fingers = {f: float(np.round(rng.uniform(*config.finger_length), 4)) for f in FINGER_NAMES}
    tone = float(rng.uniform(0.0, 1.0))
    sleeve_on = bool(rng.random() < config.sleeve_probability)
    import colorsys

    sleeve = (*colorsys.hsv_to_rgb(rng.uniform(0, 1), rng.uniform(0, 0.9), rng.uniform(0.08, 0.95)), 1.0)
    azimuth = rng.uniform(0.0, 2.0 * math.pi)
    elevation = math.radians(rng.uniform(*config.light_elevation_deg))
    direction = (math.cos(elevation) * math.cos(azimuth), math.cos(elevation) * math.sin(azimuth), math.sin(elevation))
    colour = tuple(float(v) for v in np.round(1.0 - rng.uniform(0.0, config.light_tint, size=3), 4))
    ambient, diffuse, specular = (
        float(np.round(rng.uniform(*r), 4)) for r in (config.light_ambient, config.light_diffuse, config.light_specular)
    )
    shadow = bool(rng.random() < config.shadow_probability)
    kinds = sorted(config.background_weights)
    weights = np.array([config.background_weights[k] for k in kinds], dtype=float)
    background = str(kinds[int(rng.choice(len(kinds), p=weights / weights.sum()))])
    background_seed = int(rng.integers(0, 2**31 - 1))

    drawn = Appearance(
        hand_length_m=round(length, 4),
        finger_length=fingers,
        skin_tone=round(tone, 4),
        skin_rgba=skin_rgba(tone, config.skin_palette),
        sleeve_rgba=tuple(float(v) for v in np.round(sleeve, 4)) if sleeve_on else None,
        light_direction=_unit(direction),
        light_color=colour,
        light_ambient=ambient,
        light_diffuse=diffuse,
        light_specular=specular,
        shadow=shadow,
        background=background,
        background_seed=background_seed,
    )
    if choice.classic:
        drawn = replace(classic_appearance(classic_light_direction), background_seed=background_seed)
    updates: dict = {}
    if choice.hand_length_m is not None:
        updates["hand_length_m"] = float(choice.hand_length_m)
    if choice.finger_length is not None:
        updates["finger_length"] = {f: float(choice.finger_length.get(f, 1.0)) for f in FINGER_NAMES}
    if choice.skin_tone is not None:
        updates["skin_tone"] = float(choice.skin_tone)
        updates["skin_rgba"] = skin_rgba(choice.skin_tone, config.skin_palette)
    if choice.bare_forearm:
        updates["sleeve_rgba"] = None
    elif choice.sleeve_rgba is not None:
        updates["sleeve_rgba"] = tuple(float(v) for v in choice.sleeve_rgba)
    if choice.light_direction is not None:
        updates["light_direction"] = _unit(choice.light_direction)
    if choice.light_strength is not None:
        updates["light_diffuse"] = float(choice.light_strength)
    if choice.shadow is not None:
        updates["shadow"] = bool(choice.shadow)
    if choice.background is not None:
        updates["background"] = choice.background
    return replace(drawn, **updates)


# Parsers of the command-line values (each names its flag in the error).


def _numbers(text: str, flag: str, counts: tuple[int, ...]) -> list[float]:
    try:
        values = [float(v) for v in text.split(",")]
    except ValueError:
        values = []
    if len(values) not in counts or not all(math.isfinite(v) for v in values):
        want = " or ".join(str(c) for c in counts)
        raise InputError(f"{flag} {text!r}: expected {want} comma-separated numbers")
    return values


def parse_skin(text: str) -> float:
    """``--skin``: a tone 0 (lightest) .. 1 (darkest), or a name of :data:`SKIN_TONES`."""
    if text in SKIN_TONES:
        return SKIN_TONES[text]
    try:
        return float(text)
    except ValueError:
        raise InputError(
            f"--skin {text!r}: give a tone 0 (lightest) to 1 (darkest) or one of {', '.join(SKIN_TONES)}"
        ) from None


def parse_colour(text: str, flag: str = "--sleeve") -> tuple[float, float, float, float]:
    """A colour: a name of :data:`COLOUR_NAMES`, ``#rrggbb``, or ``R,G,B`` in 0-1."""
    if text in COLOUR_NAMES:
        return (*COLOUR_NAMES[text], 1.0)
    if text.startswith("#") and len(text) == 7:
        try:
            return (*(int(text[i : i + 2], 16) / 255.0 for i in (1, 3, 5)), 1.0)
        except ValueError:
            pass
    elif "," in text:
        rgb = _numbers(text, flag, (3,))
        if all(0.0 <= v <= 1.0 for v in rgb):
            return (*rgb, 1.0)
    raise InputError(f"{flag} {text!r}: give a colour name ({', '.join(COLOUR_NAMES)}), #rrggbb or R,G,B in 0-1")


def parse_light(text: str) -> tuple[tuple[float, float, float], float | None]:
    """``--light X,Y,Z[,STRENGTH]``: direction (world frame) and optional diffuse strength."""
    values = _numbers(text, "--light", (3, 4))
    return _unit(values[:3]), (values[3] if len(values) == 4 else None)


def parse_finger_lengths(text: str) -> dict[str, float]:
    """``--finger-lengths T,I,M,R,L``: length factors of thumb, index, middle, ring, little."""
    return dict(zip(FINGER_NAMES, _numbers(text, "--finger-lengths", (len(FINGER_NAMES),))))
