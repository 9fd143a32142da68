"""The quality gates of a refinement: when the prior is kept instead, and the flag that says why.

A gate's outcome is a value (``Verdict``: the ``Refusal`` or none); code decides on it, never on
the flag's text, which calibration.json records and the log shows, word for word as before.
"""

from __future__ import annotations

import enum
from collections.abc import Mapping
from dataclasses import dataclass


class Refusal(enum.Enum):
    """Why a camera kept its prior."""

    NO_PAIRS = "no_pairs"  # no RGB frame had a matching APS frame / event window
    TOO_FEW_PAIRS = "too_few_pairs"  # fewer pairs than min_pairs
    ROTATION_BEYOND_BOUND = "rotation_beyond_bound"  # correction over max_rotation_deg
    TRANSLATION_BEYOND_BOUND = "translation_beyond_bound"  # over max_translation_m
    NO_MATCH = "no_match"  # edge alignment after refinement below min_alignment
    NO_IMPROVEMENT = "no_improvement"  # edge alignment not up by min_improvement


@dataclass(frozen=True)
class Verdict:
    """The gates' outcome for one camera: refined (no refusal), or refused and the flag."""

    refusal: Refusal | None = None
    flag: str | None = None

    @property
    def refined(self) -> bool:
        return self.refusal is None


ACCEPTED = Verdict()


def no_pairs(cam: str) -> Verdict:
    """No frame pair at all: nothing to align."""
    seen = "APS frame" if cam == "davis" else "event window"
    return Verdict(Refusal.NO_PAIRS, "no usable frame pairs (no RGB frame with a matching "
                                     f"{seen}): prior kept")


def too_few_pairs(n_pairs: int, options: Mapping) -> Verdict | None:
    """Refused when fewer than ``min_pairs`` pairs were found; None when there are enough."""
    if n_pairs >= int(options["min_pairs"]):
        return None
    return Verdict(Refusal.TOO_FEW_PAIRS, f"only {n_pairs} usable frame pairs "
                                          f"(min_pairs {options['min_pairs']}): prior kept")


def judge_refinement(rotation_deg: float, translation_m: float, before_alignment: float,
                     after_alignment: float, options: Mapping) -> Verdict:
    """The first gate a candidate fails, in order: the rotation and translation bounds, the
    alignment floor, the improvement over the prior; ``ACCEPTED`` when it passes them all.

    A NaN alignment (no pair scored) fails the floor.
    """
    if rotation_deg > float(options["max_rotation_deg"]):
        return Verdict(Refusal.ROTATION_BEYOND_BOUND,
                       f"refinement rotates {rotation_deg:.2f} deg from the prior, beyond "
                       f"max_rotation_deg {options['max_rotation_deg']}")
    if translation_m > float(options["max_translation_m"]):
        return Verdict(Refusal.TRANSLATION_BEYOND_BOUND,
                       f"refinement moves {translation_m * 1000:.1f} mm from the prior, beyond "
                       f"max_translation_m {options['max_translation_m']}")
    if not after_alignment >= float(options["min_alignment"]):
        return Verdict(Refusal.NO_MATCH,
                       "the observations do not match the prediction: edge alignment "
                       f"{after_alignment:.4f} after refinement, below min_alignment "
                       f"{options['min_alignment']}")
    if not after_alignment >= before_alignment + float(options["min_improvement"]):
        return Verdict(Refusal.NO_IMPROVEMENT,
                       "refinement does not improve the edge alignment "
                       f"({before_alignment:.4f} -> {after_alignment:.4f}, min_improvement "
                       f"{options['min_improvement']})")
    return ACCEPTED
