"""identity.of and identity.key on set-ups built by hand: what each scheme, tutor and learner puts in a set-up's
store identity, written out as the decisions of spec.py read (tests/test_spec.py holds the same decisions through
composed configs, tests/test_pinned_keys.py the paper's keys)."""

import dataclasses
import hashlib
import json
import math

import pytest

from ctrl_exp import identity
from ctrl_exp.agents import Reward, Setup
from ctrl_exp.dqn import DQN
from ctrl_exp.grid import Grid
from ctrl_exp.plants import CartPole, Pendulum

ROBUSTNESS = {"setups": 10, "seed": 2022, "perturbation": 0.05}


def of(**setup) -> dict:
    return identity.of(Setup(**setup), 0, ROBUSTNESS)


def test_the_paper_pctql_identity_holds_every_number_changing_value_and_nothing_else():
    d = of()
    grid = d.pop("grid")
    assert d == {
        "store_version": identity.STORE_VERSION, "agent": "pctql",
        "reward": {"name": "distance", "velocity_weight": 0.1, "prize": 5.0, "prize_radius": 0.05},
        "plant": {"m": 1.0, "l": 1.0, "g": 10.0, "dt": 0.05, "max_speed": 8.0, "max_torque": 2.0,
                  "theta0": math.pi, "theta_dot0": 0.0, "integrator": "semi_implicit"},
        "eps_rl": 0.03, "gamma": 0.97, "alpha_scale": 1000.0, "episodes": 10000, "steps": 400,
        "eta_fraction": 0.05, "n_minus": 300, "seed": 0, "robustness": ROBUSTNESS,
        "tutor": {"k": [5.83, 1.83], "eps_c": 0.03}, "omega": 0.01,
    }
    assert grid == Grid.paper().named() and list(grid) == ["angles", "velocities", "actions"]
    assert [len(v) for v in grid.values()] == [39, 37, 25]


def test_the_seed_and_the_design_are_in_it_as_given_and_a_perturbation_is_a_float():
    d = identity.of(Setup(), 7, {"setups": 3, "seed": 5, "perturbation": 0})
    assert d["seed"] == 7 and d["robustness"] == {"setups": 3, "seed": 5, "perturbation": 0.0}
    assert isinstance(d["robustness"]["perturbation"], float)


def test_ql_has_no_tutor_and_no_omega_ctql_a_tutor_and_no_omega():
    ql, ctql = of(agent="ql"), of(agent="ctql")
    assert "tutor" not in ql and "omega" not in ql and ql["agent"] == "ql"
    assert ctql["tutor"] == {"k": [5.83, 1.83], "eps_c": 0.03} and "omega" not in ctql
    assert of(agent="ql", omega=0.5, k=(1.0, 2.0), eps_c=0.2) == ql  # what QL never reads
    assert of(agent="ql", tutor="energy", switch_angle=0.3, pump_gain=2.0, tutor_action="continuous") == ql
    assert of(agent="ql", tutor="near_top") == ql
    assert of(agent="ctql", omega=0.5) == ctql
    assert of(omega=0.05)["omega"] == 0.05


def test_the_ablations_switches_are_in_it_only_where_read_and_not_their_default():
    assert "state_threshold" not in of(agent="ctql") and "state_threshold" not in of(state_threshold=-1.0)
    assert of(agent="ctql", state_threshold=-1.0)["state_threshold"] == -1.0
    assert "state_threshold" not in of(agent="ql", state_threshold=-1.0)
    assert "q_init" not in of() and of(q_init=2.0)["q_init"] == 2.0 and of(agent="ql", q_init=-1.0)["q_init"] == -1.0
    assert of(tutor_action="continuous")["tutor"]["action"] == "continuous"
    assert "action" not in of()["tutor"] and "tutor" not in of(agent="ql", tutor_action="continuous")


def test_a_shaped_tutor_adds_its_kind_and_angle_and_the_energy_tutor_its_pumping_and_model():
    near = of(tutor="near_top", switch_angle=0.3)["tutor"]
    assert near == {"k": [5.83, 1.83], "eps_c": 0.03, "kind": "near_top", "switch_angle": 0.3}
    energy = of(tutor="energy", pump_gain=2.0, model=(1.0, 1.1, 10.0))["tutor"]
    assert energy == {"k": [5.83, 1.83], "eps_c": 0.03, "kind": "energy", "switch_angle": 0.5, "pump_gain": 2.0,
                      "model": [1.0, 1.1, 10.0]}
    assert of(tutor="energy")["tutor"]["model"] == [1.0, 1.0, 10.0]  # None: the plant's m, l, g
    assert of(tutor="energy")["tutor"]["pump_gain"] is None
    assert "kind" not in of(switch_angle=0.3)["tutor"] and of(switch_angle=0.3) == of()  # -K x: no angle read


def test_a_learner_other_than_q_is_named_and_dqn_trades_the_state_grid_and_step_size_for_its_network():
    assert "learner" not in of() and of(learner="sarsa")["learner"] == "sarsa"
    assert of(learner="sarsa")["alpha_scale"] == 1000.0
    d = of(learner="dqn", dqn=DQN(hidden=(32,)))
    assert d["learner"] == "dqn" and "alpha_scale" not in d
    assert d["grid"] == {"actions": Grid.paper().named()["actions"]}
    fields = dataclasses.asdict(DQN(hidden=(32,)))  # every hyper-parameter of the network, as itself ...
    assert d["dqn"] == {k: list(v) if isinstance(v, tuple) else v for k, v in fields.items()
                        if k not in ("double", "tau")}
    assert d["dqn"]["hidden"] == [32]
    # ... but Double DQN's flag and the soft target's tau, added after DQN's keys were in stores: left out at DQN's
    # own values (the stored DQN set-ups keep their keys), there otherwise (other numbers)
    assert of(learner="dqn", dqn=DQN(hidden=(32,), double=True))["dqn"] == {**d["dqn"], "double": True}
    assert "tau" not in d["dqn"] and of(learner="dqn", dqn=DQN(hidden=(32,), tau=0.5))["dqn"] == {**d["dqn"],
                                                                                                   "tau": 0.5}


def test_the_gym_reward_holds_the_weights_its_plant_reads():
    assert of(reward=Reward("gym"))["reward"] == {"name": "gym", "velocity_weight": 0.1, "torque_weight": 0.001}
    cart = identity.of(Setup(agent="ql", plant=CartPole(), reward=Reward("gym"), k=(0.0,) * 4,
                             grid=Grid.of(CartPole())), 0, ROBUSTNESS)
    assert cart["reward"] == {"name": "gym"} and cart["plant"]["name"] == "cartpole"


@pytest.mark.parametrize("setup, prefix", [
    ({}, "pctql-distance-w0.01-"), ({"agent": "ql"}, "ql-distance-"), ({"agent": "ctql"}, "ctql-distance-"),
    ({"omega": 0.005, "reward": Reward("gym")}, "pctql-gym-w0.005-"),
    ({"agent": "ctql", "learner": "expected_sarsa"}, "ctql-expectedsarsa-distance-"),
])
def test_a_key_is_the_scheme_learner_reward_omega_and_twelve_hex_digits_of_the_sorted_identitys_sha256(setup, prefix):
    s = Setup(**setup)
    ident = identity.of(s, 0, ROBUSTNESS)
    digest = hashlib.sha256(json.dumps(ident, sort_keys=True).encode()).hexdigest()[:12]
    assert identity.key(s, ident) == prefix + digest
    assert identity.key(s, {**ident, "x": 1}) != identity.key(s, ident)


def test_set_ups_that_differ_in_a_plant_value_differ_in_identity():
    assert of(plant=Pendulum(m=1.1)) != of() and of(plant=Pendulum(integrator="euler")) != of()
