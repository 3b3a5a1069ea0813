"""The non-uniform discretisation (docs/model.md#grid): 38 angle cells, 37 velocities, 25 torques.

"k values in an interval" means equally spaced points including the closed end(s). A continuous value
maps to the nearest grid value; at the exact midpoint between two values the lower one wins. Angles are
nearest on the circle: -pi and pi are one cell (index 0).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from .errors import check

MAX_LUT = 1_000_000  # entries of a nearest-value lookup table (8 MB): bounds memory and set-up time
MAX_VALUE = 1e9  # grid values beyond this are not a discretisation of a physical quantity


def half_grid(breaks: list[float], counts: list[int]) -> np.ndarray:
    """Points from breaks[0] to breaks[-1]: counts[0] in [b0, b1], counts[i] in (b_i, b_i+1] after."""
    parts = [np.linspace(breaks[0], breaks[1], counts[0])]
    for lo, hi, n in zip(breaks[1:-1], breaks[2:], counts[1:]):
        parts.append(np.linspace(lo, hi, n + 1)[1:])
    return np.concatenate(parts)


def mirrored(negative_half: np.ndarray) -> np.ndarray:
    """The negative half (ending at 0) and its mirror image, 0 once."""
    return np.concatenate([negative_half, -negative_half[-2::-1]])


def paper_angles() -> np.ndarray:
    return mirrored(half_grid([-math.pi, -math.pi / 9, -math.pi / 36, 0.0], [8, 7, 5]))


def paper_velocities() -> np.ndarray:
    return mirrored(half_grid([-8.0, -1.0, 0.0], [10, 9]))


def paper_actions() -> np.ndarray:
    return mirrored(half_grid([-2.0, -0.2, 0.0], [9, 4]))


def nearest_index(values: np.ndarray, x: float) -> int:
    """Index of the value nearest to x in an increasing array; ties go to the lower index."""
    i = int(np.searchsorted(values, x))
    if i == 0:
        return 0
    if i == len(values):
        return len(values) - 1
    return i - 1 if x - values[i - 1] <= values[i] - x else i


def nearest_indices(values: np.ndarray, x: np.ndarray) -> np.ndarray:
    """nearest_index for every element of x, vectorised (equal results, tested)."""
    i = np.searchsorted(values, x)
    lower = np.clip(i - 1, 0, len(values) - 1)
    upper = np.clip(i, 0, len(values) - 1)
    pick_lower = (x - values[lower]) <= (values[upper] - x)
    out = np.where(pick_lower, lower, upper)
    out = np.where(i == 0, 0, out)
    return np.where(i == len(values), len(values) - 1, out)


def _check_increasing(name: str, values: np.ndarray) -> None:
    check(values.ndim == 1 and len(values) >= 2, name, values.tolist(), "at least 2 values")
    check(bool(np.all(np.isfinite(values))) and bool(np.all(np.abs(values) <= MAX_VALUE)), name, values.tolist(),
          f"finite values within +-{MAX_VALUE:g}")
    check(bool(np.all(np.diff(values) > 0)), name, values.tolist(), "strictly increasing values")


@dataclass(frozen=True, eq=False)
class Grid:
    """angles: increasing values from -pi to pi inclusive (both ends, one cell); velocities and actions:
    increasing values. Q-table shape: (len(angles) - 1, len(velocities), len(actions))."""

    angles: np.ndarray
    velocities: np.ndarray
    actions: np.ndarray

    def __post_init__(self):
        for name in ("angles", "velocities", "actions"):
            object.__setattr__(self, name, np.ascontiguousarray(getattr(self, name), dtype=np.float64))
            _check_increasing(f"grid.{name}", getattr(self, name))
        check(math.isclose(self.angles[0], -math.pi) and math.isclose(self.angles[-1], math.pi),
              "grid.angles", [float(self.angles[0]), float(self.angles[-1])],
              "a grid from -pi to pi, both ends included (they are one cell)")
        # the ends must be the exact same angle for the circle mapping
        self.angles[0], self.angles[-1] = -math.pi, math.pi
        for name in ("angles", "velocities", "actions"):
            object.__setattr__(self, f"{name}_lut", self.lut(name))

    @classmethod
    def paper(cls) -> Grid:
        return cls(paper_angles(), paper_velocities(), paper_actions())

    def lut(self, name: str) -> np.ndarray:
        """Bucket table for the kernel's nearest-value search: bucket b covers
        [lo + b h, lo + (b+1) h) with h a quarter of the smallest gap, and holds an index never past
        the nearest value of any x in it (one below the nearest of its start, to absorb rounding)."""
        values = getattr(self, name)
        lo, hi = values[0], values[-1]
        gap = float(np.diff(values).min())
        size = 4 * (hi - lo) / gap
        check(math.isfinite(size) and size <= MAX_LUT, f"grid.{name}", values.tolist(),
              f"values whose smallest gap is at least 4 (max - min) / {MAX_LUT:,} = {4 * (hi - lo) / MAX_LUT:.3g} "
              f"(this grid's is {gap:.3g}: its lookup table would need {size:.3g} entries)")
        n = int(math.ceil(size))
        starts = lo + np.arange(n) * ((hi - lo) / n)
        return np.maximum(nearest_indices(values, starts) - 1, 0).astype(np.int64)

    @property
    def shape(self) -> tuple[int, int, int]:
        return (len(self.angles) - 1, len(self.velocities), len(self.actions))

    def angle_cell(self, theta_wrapped: float) -> int:
        i = nearest_index(self.angles, theta_wrapped)
        return 0 if i == len(self.angles) - 1 else i

    def velocity_cell(self, theta_dot: float) -> int:
        return nearest_index(self.velocities, theta_dot)

    def action_index(self, u: float) -> int:
        return nearest_index(self.actions, u)
