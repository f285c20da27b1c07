"""Physical constants and unit conversions, in one place (SI everywhere else).

- ``STANDARD_GRAVITY``: g = 9.80665 m/s² (the datasheets' "g", and ``--gravity``'s
  default; a local value is an option, not a constant).
- ``MPS2_PER_G``, ``MPS2_PER_MG``: m/s² per g and per mg.
- ``RAD_PER_DEG``: rad per degree (so rad/s per °/s); ``RAD_PER_MDEG``: per
  millidegree (rad/s per mdps).
"""

from __future__ import annotations

import math

STANDARD_GRAVITY = 9.80665  # m/s²


class DefaultFloat(float):
    """A float option's default, told apart from the same value given by the user
    (``isinstance``): e.g. ``--gravity`` not given lets a calibration file's own
    gravity apply."""


MPS2_PER_G = STANDARD_GRAVITY
MPS2_PER_MG = STANDARD_GRAVITY * 1e-3
RAD_PER_DEG = math.pi / 180.0
RAD_PER_MDEG = RAD_PER_DEG / 1000.0

__all__ = [
    "DefaultFloat",
    "MPS2_PER_G",
    "MPS2_PER_MG",
    "RAD_PER_DEG",
    "RAD_PER_MDEG",
    "STANDARD_GRAVITY",
]
