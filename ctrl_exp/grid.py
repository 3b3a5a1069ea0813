"""A plant's discretisation: values per state variable and actions (docs/model.md#grid).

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
MAX_DIMS = 4  # state variables (the kernel's s0..s3)
MAX_VALUE = 1e9  # grid values beyond this are not a discretisation of a physical quantity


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
    lower = np.clip(i - 1, 0, len(values) - 1)  # below the first value both are 0, beyond the last both the last
    upper = np.clip(i, 0, len(values) - 1)
    return np.where((x - values[lower]) <= (values[upper] - x), lower, upper)


def _check_increasing(name: str, values: np.ndarray) -> None:
    check(values.ndim == 1 and len(values) >= 2, name, values.tolist(), "at least 2 values")
    check(bool(np.all(np.isfinite(values))) and bool(np.all(np.abs(values) <= MAX_VALUE)), name, values.tolist(),
          f"finite values within +-{MAX_VALUE:g}")
    check(bool(np.all(np.diff(values) > 0)), name, values.tolist(), "strictly increasing values")


@dataclass(frozen=True, eq=False)
class Grid:
    """dims: one increasing array of values per state variable, in the plant's order, named as the plant's
    discretization keys (the pendulum's ``angles``, ``velocities``); actions: increasing values. circular: the
    first variable is an angle from -pi to pi inclusive whose two ends are one cell.
    Q-table shape: (cells of each variable..., len(actions)). Each array is also an attribute (``grid.angles``)
    with its bucket table (``grid.angles_lut``)."""

    dims: dict
    actions: np.ndarray
    circular: bool = False

    def __post_init__(self):
        check(2 <= len(self.dims) <= MAX_DIMS, "discretization", list(self.dims), f"2 to {MAX_DIMS} state variables")
        dims = {}
        for name, values in self.dims.items():
            dims[name] = np.ascontiguousarray(values, dtype=np.float64)
            _check_increasing(f"grid.{name}", dims[name])
        object.__setattr__(self, "dims", dims)
        object.__setattr__(self, "actions", np.ascontiguousarray(self.actions, dtype=np.float64))
        _check_increasing("grid.actions", self.actions)
        if self.circular:
            first, angles = next(iter(dims.items()))
            check(math.isclose(angles[0], -math.pi) and math.isclose(angles[-1], math.pi),
                  f"grid.{first}", angles.tolist(),
                  "a grid from -pi to pi, both ends included (they are one cell)")
            # the ends must be the exact same angle for the circle mapping
            angles[0], angles[-1] = -math.pi, math.pi
        luts = {name: self._lut(name, values) for name, values in dims.items()}
        object.__setattr__(self, "luts", luts)
        object.__setattr__(self, "actions_lut", self._lut("actions", self.actions))

    def __getattr__(self, name):
        dims = self.__dict__.get("dims", {})
        if name in dims:
            return dims[name]
        if name.endswith("_lut") and name[:-4] in dims:
            return self.__dict__["luts"][name[:-4]]
        raise AttributeError(name)

    @classmethod
    def paper(cls) -> Grid:
        from .plants import Pendulum

        return cls.of(Pendulum())

    @classmethod
    def of(cls, plant, given: dict | None = None) -> Grid:
        """The plant's grid: its default values, each replaced where ``given`` has an array."""
        values = plant.default_grid()
        values.update({k: v for k, v in (given or {}).items() if v is not None})
        return cls({n: values[n] for n in plant.grid_names}, values["actions"], plant.circular)

    @staticmethod
    def _lut(name: str, values: np.ndarray) -> np.ndarray:
        """Bucket table for the kernel's nearest-value search: bucket b covers
        [lo + b h, lo + (b+1) h) with h a quarter of the smallest gap, and holds an index never past
        the nearest value of any x in it (one below the nearest of its start, to absorb rounding)."""
        lo, hi = values[0], values[-1]
        gap = float(np.diff(values).min())
        size = 4 * (hi - lo) / gap
        check(math.isfinite(size) and size <= MAX_LUT, f"grid.{name}", values.tolist(),
              f"values whose smallest gap is at least 4 (max - min) / {MAX_LUT:,} = {4 * (hi - lo) / MAX_LUT:.3g} "
              f"(this grid's is {gap:.3g}: its lookup table would need {size:.3g} entries)")
        n = int(math.ceil(size))
        starts = lo + np.arange(n) * ((hi - lo) / n)
        return np.maximum(nearest_indices(values, starts) - 1, 0).astype(np.int64)

    def named(self) -> dict[str, list[float]]:
        """Every array by name, actions last (the set-up's identity)."""
        return {**{n: v.tolist() for n, v in self.dims.items()}, "actions": self.actions.tolist()}

    @property
    def shape(self) -> tuple[int, ...]:
        sizes = [len(v) for v in self.dims.values()]
        sizes[0] -= int(self.circular)
        return (*sizes, len(self.actions))

    def kernel_arrays(self) -> tuple[tuple, tuple]:
        """The kernel's dims and luts: four of each, unused ones a single 0."""
        pad = MAX_DIMS - len(self.dims)
        values = tuple(self.dims.values()) + (np.zeros(1),) * pad
        luts = tuple(self.luts.values()) + (np.zeros(1, dtype=np.int64),) * pad
        return values, luts

    def cell(self, observed) -> int:
        """The Q-table row of an observed state (plain Python, as the kernel's ``cell``)."""
        c = 0
        for d, (values, x) in enumerate(zip(self.dims.values(), observed)):
            i = nearest_index(values, x)
            if d == 0 and self.circular and i == len(values) - 1:
                i = 0
            c = c * self.shape[d] + i
        return c

    def action_index(self, u: float) -> int:
        return nearest_index(self.actions, u)
