"""The teacher's typed config: every tuning value of teacher/, in sections, in one place.

``demograsp config dump teacher`` prints the defaults; ``--config FILE`` (or
``$DEMOGRASP_CONFIG``) overrides any of them, e.g. a TOML file with ``[teacher.fusion]
voxel_size_m = 0.004``. Each stage module defines its own section; this root gathers them.
"""

from __future__ import annotations

from pathlib import Path

from pydantic import Field

from demograsp.config import Section
from teacher.completion import CompletionConfig
from teacher.fusion import FusionConfig
from teacher.grasp import GraspConfig
from teacher.hand_colour import HandColourConfig
from teacher.hand_fit import HandFitConfig
from teacher.hand_masks import HandMaskConfig
from teacher.mask_colour import MaskColourConfig
from teacher.merge import MergeConfig
from teacher.record import RecordConfig

__all__ = ["TeacherConfig"]


class TeacherConfig(Section):
    """Every section of the teacher's config.

    Attributes:
        segmenter_weights: the segmenter's weights (default: the shipped ones, with their
            manifest beside them; the network's settings are in the manifest).
        segmenter_batch: frames segmented at once.
        silhouette_frames: keyframes whose masks the hand fit also matches.
    """

    segmenter_weights: Path | None = None
    segmenter_batch: int = Field(8, ge=1, le=64)
    mask_colour: MaskColourConfig = MaskColourConfig()
    fusion: FusionConfig = FusionConfig()
    completion: CompletionConfig = CompletionConfig()
    hand_fit: HandFitConfig = HandFitConfig()
    hand_colour: HandColourConfig = HandColourConfig()
    hand_masks: HandMaskConfig = HandMaskConfig()
    grasp: GraspConfig = GraspConfig()
    record: RecordConfig = RecordConfig()
    merge: MergeConfig = MergeConfig()
    silhouette_frames: int = Field(6, ge=0, le=64)
