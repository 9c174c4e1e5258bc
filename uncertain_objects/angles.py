"""Angle helpers: the one wrapping convention of the library's public types.

Headings of :class:`~uncertain_objects.UncertainBoxes` (a direction of travel) live in
``(-pi, pi]`` [rad], counter-clockwise from +x; see ``docs/design.md`` (frames).
"""

from __future__ import annotations

import numpy as np


def wrap_angle(a):
    """Angles [rad] wrapped to ``(-pi, pi]`` (so ``pi`` stays ``pi`` and ``-pi`` -> ``pi``).

    Examples
    --------
    >>> [round(float(v), 6) for v in wrap_angle(np.array([-np.pi, 0.0, 3 * np.pi / 2]))]
    [3.141593, 0.0, -1.570796]
    """
    a = np.asarray(a, dtype=np.float64)
    return np.pi - np.mod(np.pi - a, 2 * np.pi)
