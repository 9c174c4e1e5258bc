"""The KITTI object benchmark's difficulty levels and which objects each one counts.

The rules are those of the benchmark's development kit (``evaluate_object.cpp``) and of
its widely used Python port (``clean_data`` in kitti-object-eval-python):

- a label counts for class C at a difficulty when its type is C, its 2-D box is taller
  than the level's minimum height, and it is neither more occluded nor more truncated
  than the level allows;
- a label of class C that fails the difficulty test, and every label of C's neighbouring
  class (Van for Car, Person_sitting for Pedestrian), is *ignored*: a detection matched
  to it is neither a true nor a false positive, and missing it is no false negative;
- labels of any other type (DontCare included) take no part;
- a detection whose 2-D box is lower than the level's minimum height is ignored,
  whatever its class; otherwise it takes part when its type is C.

The levels are cumulative: an easy object also counts at moderate and hard.
"""

from __future__ import annotations

import numpy as np

__all__ = [
    "DIFFICULTIES", "MIN_HEIGHT", "MAX_OCCLUSION", "MAX_TRUNCATION", "NEIGHBOUR_CLASS",
    "MIN_OVERLAP", "IGNORED", "COUNTED", "EXCLUDED", "difficulty_index",
    "label_flags", "detection_flags",
]

DIFFICULTIES = ("easy", "moderate", "hard")
MIN_HEIGHT = (40.0, 25.0, 25.0)
"""Minimum 2-D box height per level [px]: a label must be taller, a detection not lower."""
MAX_OCCLUSION = (0, 1, 2)
"""Highest occlusion state per level (0 visible, 1 partly, 2 largely, 3 unknown)."""
MAX_TRUNCATION = (0.15, 0.3, 0.5)
"""Highest truncation per level (share of the object outside the image)."""
NEIGHBOUR_CLASS = {"car": "van", "pedestrian": "person_sitting"}
"""Per evaluated class (lower case), the label type that is ignored rather than missed."""
MIN_OVERLAP = {"car": 0.7, "pedestrian": 0.5, "cyclist": 0.5, "van": 0.7,
               "person_sitting": 0.5, "truck": 0.7}
"""BEV IoU a detection must exceed to match a label, per class (the benchmark's
``overlap_0_7`` row for the bird's-eye view)."""

# Flag values, as in the benchmark's code.
COUNTED = 0
IGNORED = 1
EXCLUDED = -1


def difficulty_index(difficulty: str) -> int:
    """0, 1, 2 for 'easy', 'moderate', 'hard'."""
    try:
        return DIFFICULTIES.index(difficulty)
    except ValueError:
        raise ValueError(f"difficulty must be one of {DIFFICULTIES}, got {difficulty!r}") \
            from None


def label_flags(types, heights, occluded, truncated, cls: str, difficulty: str) -> np.ndarray:
    """Role of each label for one class and difficulty.

    Parameters
    ----------
    types : (N,) label types (any case).
    heights : (N,) 2-D box heights, bottom - top [px].
    occluded : (N,) occlusion states.
    truncated : (N,) truncation shares.
    cls : the evaluated class.
    difficulty : 'easy', 'moderate' or 'hard'.

    Returns
    -------
    (N,) int8: ``COUNTED`` (0), ``IGNORED`` (1) or ``EXCLUDED`` (-1).
    """
    d = difficulty_index(difficulty)
    names = np.char.lower(np.asarray(types, dtype=str).reshape(-1))
    cls = cls.lower()
    same = names == cls
    neighbour = names == NEIGHBOUR_CLASS.get(cls, "\0")
    hard_case = ((np.asarray(occluded) > MAX_OCCLUSION[d])
                 | (np.asarray(truncated) > MAX_TRUNCATION[d])
                 | (np.asarray(heights) <= MIN_HEIGHT[d]))
    flags = np.full(names.shape, EXCLUDED, dtype=np.int8)
    flags[neighbour | (same & hard_case)] = IGNORED
    flags[same & ~hard_case] = COUNTED
    return flags


def detection_flags(types, heights, cls: str, difficulty: str) -> np.ndarray:
    """Role of each detection for one class and difficulty.

    Parameters
    ----------
    types : (N,) detection types (any case).
    heights : (N,) 2-D box heights [px]; the sign is dropped, as in the benchmark.
    cls : the evaluated class.
    difficulty : 'easy', 'moderate' or 'hard'.

    Returns
    -------
    (N,) int8: ``COUNTED`` (0), ``IGNORED`` (1: too low, whatever its class) or
    ``EXCLUDED`` (-1: another class).
    """
    d = difficulty_index(difficulty)
    names = np.char.lower(np.asarray(types, dtype=str).reshape(-1))
    flags = np.where(names == cls.lower(), COUNTED, EXCLUDED).astype(np.int8)
    flags[np.abs(np.asarray(heights)) < MIN_HEIGHT[d]] = IGNORED
    return flags
