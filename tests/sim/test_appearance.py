"""Demonstrations that do not all look alike: what is drawn from the seed, what the flags fix."""

from __future__ import annotations

import argparse
import json

import numpy as np
import pytest

from demograsp.demo_folder import MASK_HAND, read_demo_folder
from demograsp.errors import InputError
from demograsp.hand import FINGER_NAMES, KEYPOINT_NAMES, hand_length_m
from sim.config import AppearanceConfig
from sim.demonstrator.appearance import AppearanceChoice, draw_appearance, parse_colour, parse_light, parse_skin


def test_every_background_name_has_a_builder():
    from sim.demonstrator.background import BACKGROUNDS
    from sim.demonstrator.looks import BACKGROUND_KINDS

    assert tuple(BACKGROUNDS) == BACKGROUND_KINDS
    assert set(AppearanceConfig().background_weights) <= set(BACKGROUND_KINDS)


def test_the_seed_draws_varied_hands_lights_and_backgrounds():
    config = AppearanceConfig()
    drawn = [draw_appearance(seed) for seed in range(60)]
    assert draw_appearance(7) == drawn[7]  # reproducible
    lengths = [a.hand_length_m for a in drawn]
    assert config.hand_length_m[0] <= min(lengths) and max(lengths) <= config.hand_length_m[1]
    assert max(lengths) - min(lengths) > 0.03
    tones = [a.skin_tone for a in drawn]
    assert min(tones) < 0.15 and max(tones) > 0.85  # light to dark
    assert {a.background for a in drawn} == {"plain", "clutter", "textured"}
    assert any(a.sleeve_rgba is None for a in drawn) and any(a.sleeve_rgba is not None for a in drawn)
    assert len({a.light_direction for a in drawn}) == len(drawn)
    assert {a.shadow for a in drawn} == {True, False}
    for a in drawn[:10]:
        assert hand_length_m(a.hand_geometry()) == pytest.approx(a.hand_length_m, abs=1e-9)
        assert set(a.finger_length) == set(FINGER_NAMES)


def test_a_fixed_part_leaves_the_rest_as_drawn():
    free = draw_appearance(11)
    fixed = draw_appearance(11, AppearanceChoice(hand_length_m=0.17, background="plain", skin_tone=1.0))
    assert fixed.hand_length_m == 0.17 and fixed.background == "plain" and fixed.skin_tone == 1.0
    assert fixed.skin_rgba[:3] == pytest.approx(AppearanceConfig().skin_palette[-1])
    assert (fixed.light_direction, fixed.sleeve_rgba, fixed.finger_length) == (
        free.light_direction,
        free.sleeve_rgba,
        free.finger_length,
    )
    classic = draw_appearance(11, AppearanceChoice(classic=True))
    assert classic.background == "none" and classic.sleeve_rgba is None and classic.light_ambient == 0.6


@pytest.mark.parametrize(
    "call,match",
    [
        (lambda: parse_skin("purple"), "--skin 'purple'"),
        (lambda: parse_colour("teal-ish"), "--sleeve 'teal-ish'"),
        (lambda: parse_light("0,0,0"), "must not be zero"),
        (lambda: parse_light("1,2"), "--light '1,2': expected 3 or 4"),
        (lambda: draw_appearance(0, AppearanceChoice(hand_length_m=0.5)), "--hand-length 0.5"),
        (lambda: draw_appearance(0, AppearanceChoice(skin_tone=1.5)), "--skin 1.5"),
        (lambda: draw_appearance(0, AppearanceChoice(background="beach")), "--background 'beach'"),
    ],
)
def test_bad_appearance_values_are_refused(call, match):
    with pytest.raises(InputError, match=match):
        call()


def _record(tmp_path, name, *flags):
    from sim.commands.record_demo import add_record_demo_command

    parser = argparse.ArgumentParser()
    add_record_demo_command(parser.add_subparsers())
    out = tmp_path / name
    common = ["--object", "block", "--grasp", "side", "--frames", "2", "--image-scale", "0.4", "--no-noise"]
    args = parser.parse_args(["record-demo", "--out", str(out), *common, "--seed", "3", "--json", *flags])
    assert args.func(args) == 0
    return read_demo_folder(out)


def test_flags_fix_the_look_and_only_gt_records_it(tmp_path, capsys):
    flags = ["--skin", "dark", "--sleeve", "red", "--light", "0,0.3,1,0.6", "--shadow", "off", "--background", "plain"]
    small = _record(tmp_path, "small", "--hand-length", "0.16", *flags)
    large = _record(tmp_path, "large", "--hand-length", "0.21", *flags)
    light = _record(tmp_path, "light", "--hand-length", "0.21", *flags[2:], "--skin", "light")
    capsys.readouterr()
    info, gt = small.gt()
    drawn = info["appearance"]
    assert drawn["hand_length_m"] == 0.16 and drawn["sleeve_rgba"] == list(parse_colour("red"))
    assert drawn["skin_tone"] == parse_skin("dark") and drawn["light_diffuse"] == 0.6 and drawn["shadow"] is False
    assert drawn["background"] == "plain" and drawn["background_built"]["kind"] == "plain"
    # meta.json (what the teacher reads) says nothing of the look
    meta_text = json.dumps(small.meta)
    for word in ("appearance", "skin", "sleeve", "light", "background", "clutter", "hand_length"):
        assert word not in meta_text
    # The hands really differ in size: the knuckle span scales with the hand length.
    names = list(KEYPOINT_NAMES)

    def span(folder):
        kp = folder.gt()[1]["keypoints_object"]
        return np.linalg.norm(kp[names.index("index_mcp")] - kp[names.index("little_mcp")])

    assert span(large) / span(small) == pytest.approx(0.21 / 0.16, rel=0.02)

    # The sleeve is red and the skin dark (or light): look at the rendered pixels of the hand's links.
    def hand_pixels(folder):
        return folder.color(0).astype(float)[folder.gt_mask(0) == MASK_HAND]

    hand_dark, hand_light = hand_pixels(large), hand_pixels(light)
    assert len(hand_dark) > 50 and len(hand_light) > 50
    assert np.median(hand_light.sum(axis=1)) > np.median(hand_dark.sum(axis=1)) + 60
    red = hand_dark[(hand_dark[:, 0] > 1.8 * hand_dark[:, 1]) & (hand_dark[:, 0] > 1.8 * hand_dark[:, 2])]
    assert len(red) > 20  # the sleeve
    # The plain wall stands behind: depth readings where there used to be none.
    depth, mask = large.depth_m(0), large.gt_mask(0)
    wall = depth[(mask == 0)]
    assert (wall > 0).mean() > 0.95 and wall[wall > 0].min() >= AppearanceConfig().wall_distance_m[0] - 0.01
