"""Camera footprints and the detection model.

A footprint is the patch of sea one sensor frame sees, in the local frame. The grid flight model's
footprint is its cell (an axis-aligned square); attitude-true footprints of the flying models are
polygons. Detection is cookie-cutter: inside the footprint a present target is detected with
POD = 1 - miss probability, outside never.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np


def nadir_footprint_side_m(altitude_m: float, fov_deg: float) -> float:
    """Side of the square seen straight down from `altitude_m` with a square field of view `fov_deg`."""
    return 2.0 * altitude_m * math.tan(math.radians(fov_deg) / 2.0)


@dataclass(frozen=True)
class RectFootprint:
    """Axis-aligned rectangle [east0, east1) x [north0, north1) in metres."""

    east0_m: float
    east1_m: float
    north0_m: float
    north1_m: float

    @classmethod
    def square(cls, centre_east_m: float, centre_north_m: float, side_m: float) -> "RectFootprint":
        h = side_m / 2.0
        return cls(centre_east_m - h, centre_east_m + h, centre_north_m - h, centre_north_m + h)

    @property
    def area_m2(self) -> float:
        return (self.east1_m - self.east0_m) * (self.north1_m - self.north0_m)

    def contains(self, east_m, north_m):
        e, n = np.asarray(east_m), np.asarray(north_m)
        return (e >= self.east0_m) & (e < self.east1_m) & (n >= self.north0_m) & (n < self.north1_m)

    def corners(self) -> np.ndarray:
        return np.array([[self.east0_m, self.north0_m], [self.east1_m, self.north0_m],
                         [self.east1_m, self.north1_m], [self.east0_m, self.north1_m]])


class Detector:
    """Cookie-cutter detection with a miss probability, drawing from the sensor stream."""

    def __init__(self, pod: float, rng: np.random.Generator):
        if not 0.0 <= pod <= 1.0:
            raise ValueError(f"POD must be in [0, 1], got {pod}")
        self.pod = pod
        self.rng = rng

    def detect(self, target_inside: bool) -> bool:
        if not target_inside or self.pod <= 0.0:
            return False
        if self.pod >= 1.0:
            return True
        return bool(self.rng.random() < self.pod)
