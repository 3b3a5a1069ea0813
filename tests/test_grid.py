"""The grid's own checks and its lookup table, directly: every refusal names the parameter and what is allowed, and
the bucket table holds, for each bucket, an index never past the nearest value of any point in it."""

import copy
import math
import pickle

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from ctrl_exp.errors import ConfigError
from ctrl_exp.grid import MAX_LUT, MAX_VALUE, Grid, nearest_index
from ctrl_exp.plants import CartPole, Pendulum

ANGLES = np.linspace(-math.pi, math.pi, 9)
VELOCITIES = np.linspace(-8.0, 8.0, 5)
ACTIONS = np.array([-2.0, 0.0, 2.0])


def _refused(dims, actions=ACTIONS, circular=True):
    with pytest.raises(ConfigError) as err:
        Grid(dims, actions, circular)
    return err.value


@pytest.mark.parametrize("values,allowed", [
    ([1.0], "at least 2 values"),
    ([[0.0, 1.0], [2.0, 3.0]], "at least 2 values"),  # not one-dimensional
    ([0.0, math.inf], f"finite values within +-{MAX_VALUE:g}"),
    ([0.0, math.nan], f"finite values within +-{MAX_VALUE:g}"),
    ([-2e9, 0.0], f"finite values within +-{MAX_VALUE:g}"),
    ([0.0, 2e9], f"finite values within +-{MAX_VALUE:g}"),
    ([0.0, 1.0, 1.0], "strictly increasing values"),
    ([0.0, 2.0, 1.0], "strictly increasing values"),
])
def test_a_grid_variable_is_refused_naming_it_and_what_is_allowed(values, allowed):
    err = _refused({"angles": ANGLES, "velocities": np.array(values)})
    assert err.parameter == "grid.velocities" and err.allowed == allowed
    assert err.value == np.asarray(values, dtype=float).tolist() or np.isnan(err.value).any()
    err = _refused({"angles": ANGLES, "velocities": VELOCITIES}, actions=np.array(values))
    assert err.parameter == "grid.actions" and err.allowed == allowed


def test_the_edges_of_the_checks_are_allowed():
    g = Grid({"angles": ANGLES, "velocities": np.array([-MAX_VALUE, MAX_VALUE])}, np.array([0.0, 1.0]), True)
    assert g.shape == (8, 2, 2)  # two values, the largest allowed, are a grid; 9 angles are 8 cells on a circle


@pytest.mark.parametrize("n", [1, 5])
def test_two_to_four_state_variables(n):
    dims = {f"v{i}": np.array([0.0, 1.0]) for i in range(n)}
    err = _refused(dims, circular=False)
    assert err.parameter == "discretization" and err.allowed == "2 to 4 state variables"
    assert Grid({f"v{i}": np.array([0.0, 1.0]) for i in range(4)}, ACTIONS).shape == (2, 2, 2, 2, 3)


@pytest.mark.parametrize("angles", [np.linspace(-3.0, math.pi, 5), np.linspace(-math.pi, 3.0, 5)])
def test_a_circular_grid_runs_from_minus_pi_to_pi(angles):
    err = _refused({"angles": angles, "velocities": VELOCITIES})
    assert err.parameter == "grid.angles" and "from -pi to pi, both ends included" in err.allowed


def test_a_circular_grids_ends_are_made_the_exact_angles():
    near = ANGLES.copy()
    near[0], near[-1] = -math.pi + 1e-12, math.pi - 1e-12
    g = Grid({"angles": near, "velocities": VELOCITIES}, ACTIONS, True)
    assert g.angles[0] == -math.pi and g.angles[-1] == math.pi and g.circular
    assert g.shape == (8, 5, 3) and Grid({"angles": ANGLES, "velocities": VELOCITIES}, ACTIONS).shape == (9, 5, 3)


def test_a_lookup_table_beyond_its_limit_is_refused_with_the_sizes():
    values = np.array([0.0, 1e-6, 1.0])  # a gap of 1e-6 over a span of 1: 4e6 entries
    err = _refused({"angles": ANGLES, "velocities": values})
    assert err.parameter == "grid.velocities"
    assert err.allowed == (f"values whose smallest gap is at least 4 (max - min) / {MAX_LUT:,} = 4e-06 (this grid's "
                           "is 1e-06: its lookup table would need 4e+06 entries)")
    fits = np.array([0.0, 4.0 / MAX_LUT, 1.0])  # exactly at the limit: allowed
    assert len(Grid({"angles": ANGLES, "velocities": fits}, ACTIONS, True).velocities_lut) == MAX_LUT


@given(st.lists(st.floats(-50, 50).map(lambda v: round(v, 2)), min_size=2, max_size=15, unique=True))
@settings(max_examples=40, deadline=None, derandomize=True)
def test_each_bucket_holds_an_index_never_past_the_nearest_value_of_its_points(raw):
    values = np.sort(np.asarray(raw))
    g = Grid({"angles": ANGLES, "velocities": values}, ACTIONS, True)
    lut = g.velocities_lut
    lo, hi = values[0], values[-1]
    n = len(lut)
    assert n == math.ceil(4 * (hi - lo) / np.diff(values).min()) and lut.dtype == np.int64
    width = (hi - lo) / n
    for b, index in enumerate(lut):
        start = lo + b * width
        points = np.linspace(start, start + width, 7)[:-1]
        assert 0 <= index <= min(nearest_index(values, float(p)) for p in points)
        assert index >= max(0, nearest_index(values, float(start)) - 1)  # one below the start's nearest at most


def test_arrays_are_attributes_by_name_and_nothing_else_is():
    g = Grid.of(CartPole())
    assert g.x.tolist() == g.dims["x"].tolist() and g.theta_dot_lut is g.luts["theta_dot"]
    for missing in ("angles", "x_lut_lut", "actions_lut_x"):
        with pytest.raises(AttributeError, match=f"^{missing}$"):
            getattr(g, missing)
    assert list(g.named()) == ["x", "x_dot", "theta", "theta_dot", "actions"]


def test_a_plants_grid_takes_the_given_arrays_and_keeps_its_defaults_elsewhere():
    p = Pendulum()
    g = Grid.of(p, {"actions": np.array([-1.0, 1.0]), "velocities": None})
    assert g.actions.tolist() == [-1.0, 1.0] and g.velocities.tolist() == p.default_grid()["velocities"].tolist()
    assert g.circular and not Grid.of(CartPole()).circular
    dims, luts = g.kernel_arrays()
    assert len(dims) == len(luts) == 4 and dims[0] is g.angles and dims[2].tolist() == [0.0]


def test_a_refusal_names_the_values_given():
    """The value a refusal prints is what was given: the variables, the angles, the too finely spaced values."""
    assert _refused({"v0": np.array([0.0, 1.0])}, circular=False).value == ["v0"]
    angles = np.linspace(-3.0, math.pi, 5)
    err = _refused({"angles": angles, "velocities": VELOCITIES})
    assert err.value == angles.tolist()
    assert err.allowed == "a grid from -pi to pi, both ends included (they are one cell)"
    fine = np.array([0.0, 1e-6, 1.0])
    assert _refused({"angles": ANGLES, "velocities": fine}).value == fine.tolist()
    err = _refused({"angles": ANGLES, "velocities": VELOCITIES}, actions=fine)
    assert err.parameter == "grid.actions" and err.value == fine.tolist()


def test_a_lookup_tables_limit_is_stated_for_the_grids_own_span():
    values = np.array([1.0, 1.0 + 1e-6, 3.0])  # a span of 2 from 1: the smallest gap allowed is 4 x 2 / 10^6
    err = _refused({"angles": ANGLES, "velocities": values})
    assert f"/ {MAX_LUT:,} = 8e-06 (this grid's is 1e-06: its lookup table would need 8e+06 entries)" in err.allowed


def test_given_lists_of_integers_become_float_arrays():
    g = Grid({"a": [0, 1, 2], "b": [0, 1]}, [0, 1])
    for values in (*g.dims.values(), g.actions):
        assert isinstance(values, np.ndarray) and values.dtype == np.float64
    assert g.named() == {"a": [0.0, 1.0, 2.0], "b": [0.0, 1.0], "actions": [0.0, 1.0]} and g.shape == (3, 2, 2)


def test_a_grid_is_copied_and_pickled_whole():
    """The loky workers get their set-ups pickled; a copy has every array and table of the original."""
    g = Grid.of(Pendulum())
    for other in (copy.deepcopy(g), pickle.loads(pickle.dumps(g))):
        assert other.named() == g.named() and other.angles_lut.tolist() == g.angles_lut.tolist()
