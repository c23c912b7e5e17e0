"""``demograsp sim record-demo``: record a simulated human demonstration folder."""

from __future__ import annotations

import argparse
import json
from pathlib import Path

__all__ = ["add_record_demo_command", "add_appearance_args", "appearance_choice"]


def appearance_choice(args: argparse.Namespace):
    """The :class:`~sim.demonstrator.appearance.AppearanceChoice` the appearance flags make.

    Raises:
        InputError: a malformed flag value (the message names the flag).
    """
    from sim.demonstrator.appearance import (
        AppearanceChoice,
        parse_colour,
        parse_finger_lengths,
        parse_light,
        parse_skin,
    )

    direction, strength = parse_light(args.light) if args.light else (None, None)
    sleeve = args.sleeve
    return AppearanceChoice(
        classic=args.classic_look,
        hand_length_m=args.hand_length,
        finger_length=parse_finger_lengths(args.finger_lengths) if args.finger_lengths else None,
        skin_tone=parse_skin(args.skin) if args.skin is not None else None,
        sleeve_rgba=parse_colour(sleeve) if sleeve not in (None, "none") else None,
        bare_forearm=sleeve == "none",
        light_direction=direction,
        light_strength=strength,
        shadow={"on": True, "off": False}[args.shadow] if args.shadow else None,
        background=args.background,
    )


def add_appearance_args(p: argparse.ArgumentParser) -> None:
    """The flags that fix parts of a demonstration's look (by default all drawn from --seed)."""
    from sim.demonstrator.looks import BACKGROUND_KINDS, COLOUR_NAMES, SKIN_TONES

    g = p.add_argument_group(
        "appearance", "drawn from --seed unless fixed here; recorded in gt/info.json, never in meta.json"
    )
    g.add_argument("--hand-length", type=float, metavar="M", help="hand length, wrist to middle fingertip (m)")
    g.add_argument(
        "--finger-lengths", metavar="T,I,M,R,L", help="finger length factors (thumb .. little), e.g. 1,1,1,1,1"
    )
    g.add_argument("--skin", metavar="TONE", help=f"skin tone 0 (lightest) .. 1 (darkest) or {', '.join(SKIN_TONES)}")
    g.add_argument(
        "--sleeve",
        metavar="COLOUR",
        help=f"sleeve colour ({', '.join(COLOUR_NAMES)}, #rrggbb or R,G,B) or 'none' for a bare forearm",
    )
    g.add_argument("--light", metavar="X,Y,Z[,S]", help="light direction (world frame) and diffuse strength S (0-2)")
    g.add_argument("--shadow", choices=("on", "off"), help="render shadows or not")
    g.add_argument("--background", choices=BACKGROUND_KINDS, help="what stands behind the object")
    g.add_argument(
        "--classic-look",
        action="store_true",
        help="the fixed look of earlier builds (adult hand, one skin colour, bare forearm, default light, "
        "no background); other appearance flags still apply",
    )


def _run(args: argparse.Namespace) -> int:
    import sys

    from demograsp.progress import progress_bar
    from sim.demonstrator.recorder import DemoConfig, record_demo

    config = DemoConfig(
        appearance=appearance_choice(args),
        object_name=args.object,
        object_dirs=list(args.object_dir),
        grasp=args.grasp,
        frames=args.frames,
        fraction=args.fraction,
        seed=args.seed,
        clutter=args.clutter,
        depth_noise=not args.no_noise,
        write_masks=args.write_masks,
        image_scale=args.image_scale,
        notes=args.notes,
    )
    for d in config.object_dirs:
        if not d.is_dir():
            from demograsp.errors import InputError

            raise InputError(f"--object-dir {d}: no such folder")
    for warning in config.validate():
        print(f"record-demo: warning: {warning}", file=sys.stderr)
    progress = progress_bar(
        config.frames_kept(), "record-demo", unit="frame", enabled=not (args.json or args.quiet), leave=True
    )
    summary = record_demo(config, args.out, overwrite=args.overwrite, progress=progress)
    if args.json:
        print(json.dumps(summary.to_dict(), indent=2))
    else:
        w, h = summary.image_size
        print(
            f"record-demo: wrote {summary.frames_written} of {summary.frames_total} frames ({w}x{h}) of "
            f"{summary.object_name!r} held in a {summary.grasp} grasp to {summary.out_dir}\n"
            f"  fingers in contact: {', '.join(summary.fingers_in_contact)}; closest hand-object distance "
            f"{summary.min_hand_object_distance_m * 1000:.2f} mm\n"
            f"  {summary.seconds:.1f} s ({summary.seconds_per_frame * 1000:.0f} ms per frame), seed {summary.seed}"
        )
    return 0


def add_record_demo_command(sub: argparse._SubParsersAction) -> None:
    """Add ``record-demo`` to the ``demograsp sim`` command group."""
    from demograsp.grasp_kinds import GRASP_KIND_HELP

    kinds = "; ".join(f"{name}: {text}" for name, text in GRASP_KIND_HELP.items())
    p = sub.add_parser(
        "record-demo",
        help="record a simulated human demonstration (hand turns the object before a camera)",
        description="A human hand holds the object in a grasp of the named kind and turns it once around "
        "about 0.5 m in front of a static RGB-D camera. Writes a demonstration folder: color/, "
        "depth/ (uint16 mm), intrinsic.json, meta.json, and gt/ (ground truth, evaluation only).",
    )
    p.add_argument("--out", type=Path, required=True, metavar="DIR", help="demonstration folder to write")
    p.add_argument("--object", default="mug", help="object name (built-in or from --object-dir; default: %(default)s)")
    p.add_argument(
        "--object-dir",
        type=Path,
        action="append",
        default=[],
        metavar="DIR",
        help="folder of <Name>/model.urdf objects, e.g. ../shared/objects/ycb (repeatable)",
    )
    p.add_argument("--grasp", default="side", metavar="KIND", help=f"grasp kind ({kinds}; default: %(default)s)")
    p.add_argument(
        "--frames",
        type=int,
        default=120,
        help="frames of the whole turn (the paper: 100-400; accepted 2-2000; default: %(default)s)",
    )
    p.add_argument(
        "--fraction",
        type=float,
        default=1.0,
        help="keep only the first F of the sequence, 0 < F <= 1 (default: %(default)s)",
    )
    p.add_argument(
        "--seed", type=int, default=0, help="start angle, wobble, noise and appearance seed (default: %(default)s)"
    )
    p.add_argument("--clutter", action="store_true", help="same as --background clutter (random boxes behind)")
    p.add_argument("--no-noise", action="store_true", help="exact depth (no sensor noise model)")
    p.add_argument(
        "--write-masks",
        action="store_true",
        help="also write the optional top-level mask/ (0 background, 1 hand, 2 object)",
    )
    p.add_argument(
        "--image-scale", type=float, default=1.0, help="render at this fraction of 640x480 (default: %(default)s)"
    )
    p.add_argument("--notes", default="", help="free text stored in meta.json")
    p.add_argument("--overwrite", action="store_true", help="replace an existing demonstration folder at --out")
    p.add_argument("--quiet", action="store_true", help="no progress bar")
    p.add_argument("--json", action="store_true", help="print the summary as JSON")
    add_appearance_args(p)
    p.set_defaults(func=_run)
