"""teacher.hand_colour: hand and object surface told apart by colour beside the fitted hand."""

from __future__ import annotations

import numpy as np
import pytest

from teacher.hand_colour import HandColourConfig, hand_coloured_before_fit, split_by_colour

SKIN = (150, 100, 70)
YELLOW = (220, 190, 40)


def _grid(x0, x1, y0, y1, z, step=0.003):
    x, y = np.meshgrid(np.arange(x0, x1, step), np.arange(y0, y1, step))
    return np.column_stack([x.ravel(), y.ravel(), np.full(x.size, z)])


def _colours(n, rgb, rng):
    return np.clip(np.asarray(rgb, float) + rng.normal(0.0, 6.0, size=(n, 3)), 0, 255).astype(np.uint8)


@pytest.fixture
def scene():
    """A yellow slab (object, top at z=0) and a 'finger': a box 2 cm wide lying on it, as the fitted hand.

    The fused object surface holds the slab's top plus a patch of the finger's top (skin,
    16 mm up: a finger the segmenter called object); the fused hand surface holds the finger's
    top (skin) plus a patch of the slab beside it (yellow: object the segmenter called hand).
    """
    import trimesh

    rng = np.random.default_rng(0)
    finger = trimesh.creation.box(extents=(0.10, 0.02, 0.016))
    finger.apply_translation((0.0, 0.0, 0.008))
    slab = _grid(-0.08, 0.08, -0.06, 0.06, 0.0)
    slab = slab[np.abs(slab[:, 1]) > 0.012]  # under the finger it is hidden
    finger_top = _grid(-0.05, 0.05, -0.009, 0.009, 0.016)
    fingers_as_object = finger_top[finger_top[:, 0] < 0.0]
    object_as_hand = slab[(np.abs(slab[:, 1]) > 0.02) & (np.abs(slab[:, 1]) < 0.035) & (slab[:, 0] > 0.02)]
    points = np.concatenate([slab, fingers_as_object])
    colours = np.concatenate([_colours(len(slab), YELLOW, rng), _colours(len(fingers_as_object), SKIN, rng)])
    hand_points = np.concatenate([finger_top, object_as_hand])
    hand_colours = np.concatenate([_colours(len(finger_top), SKIN, rng), _colours(len(object_as_hand), YELLOW, rng)])
    return {
        "points": points,
        "colours": colours,
        "fingers": np.arange(len(slab), len(points)),
        "slab": np.arange(len(slab)),
        "hand_points": hand_points,
        "hand_colours": hand_colours,
        "object_as_hand": np.arange(len(finger_top), len(hand_points)),
        "finger_top": np.arange(len(finger_top)),
        "mesh": (np.asarray(finger.vertices), np.asarray(finger.faces)),
        "slab_xyz": slab,
    }


def _split(s, colours=None, hand_colours=None, config=HandColourConfig()):
    return split_by_colour(
        s["points"],
        s["colours"] if colours is None else colours,
        s["hand_points"],
        s["hand_colours"] if hand_colours is None else hand_colours,
        *s["mesh"],
        config,
    )


def test_skin_coloured_object_surface_on_the_finger_goes_and_yellow_hand_surface_beside_it_joins(scene):
    hand_coloured, object_coloured = _split(scene)
    assert hand_coloured[scene["fingers"]].mean() > 0.95  # the finger fused as object, 16 mm above the slab
    near_slab = scene["slab"][np.abs(scene["slab_xyz"][:, 1]) < 0.03]  # the slab beside the finger stays
    assert hand_coloured[near_slab].mean() < 0.02
    assert object_coloured[scene["object_as_hand"]].mean() > 0.95  # the slab fused as hand joins the object
    assert not object_coloured[scene["finger_top"]].any()  # the finger fused as hand stays hand


def test_an_object_coloured_like_the_hand_moves_nothing_either_way(scene):
    rng = np.random.default_rng(1)
    skin_object = _colours(len(scene["points"]), SKIN, rng)
    skin_hand = _colours(len(scene["hand_points"]), SKIN, rng)
    hand_coloured, object_coloured = _split(scene, skin_object, skin_hand)
    assert hand_coloured.mean() < 0.05 and object_coloured.mean() < 0.05


def test_without_colours_or_samples_or_when_switched_off_nothing_moves(scene):
    s = scene
    for out in (
        split_by_colour(s["points"], None, s["hand_points"], s["hand_colours"], *s["mesh"]),
        split_by_colour(s["points"], s["colours"], s["hand_points"], None, *s["mesh"]),
        split_by_colour(s["points"], s["colours"], s["hand_points"], s["hand_colours"], s["mesh"][0], np.zeros((0, 3))),
        _split(s, config=HandColourConfig(min_samples=100_000)),
    ):
        assert not out[0].any() and not out[1].any()
    off = _split(s, config=HandColourConfig(radius_m=0.0, object_near_m=0.0))
    assert not off[0].any() and not off[1].any()
    hand_coloured, object_coloured = _split(s)
    assert hand_coloured.shape == (len(s["points"]),) and object_coloured.shape == (len(s["hand_points"]),)
    again = _split(s)  # seeded: the same input gives the same masks
    assert (again[0] == hand_coloured).all() and (again[1] == object_coloured).all()


def test_before_the_fit_the_fused_hand_stands_for_the_hand_and_takes_the_finger_out_of_the_object(scene):
    s = scene
    hand_points, hand_colours = s["hand_points"][s["finger_top"]], s["hand_colours"][s["finger_top"]]
    drop = hand_coloured_before_fit(s["points"], s["colours"], hand_points, hand_colours)
    assert drop[s["fingers"]].mean() > 0.95  # the finger fused as object
    assert drop[s["slab"]].mean() < 0.01  # the slab, right beside the finger, stays
    rng = np.random.default_rng(2)
    skin_object = _colours(len(s["points"]), SKIN, rng)  # colours overlap: nothing is taken out
    assert hand_coloured_before_fit(s["points"], skin_object, hand_points, hand_colours).mean() < 0.05
    assert not hand_coloured_before_fit(s["points"], None, hand_points, hand_colours).any()
    assert not hand_coloured_before_fit(
        s["points"], s["colours"], hand_points, hand_colours, HandColourConfig(radius_m=0.0)
    ).any()
