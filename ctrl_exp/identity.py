"""A set-up's store identity: everything that changes its numbers, and nothing else, in one canonical form; its
hash names the set-up's folder in the store (store.py).

Two set-ups with one identity are one computation and share one folder, so a field left out lets set-ups that differ
in it be served each other's results, and a field put in that changes no number computes the same bits twice.
Numbers arrive as the engine's dataclasses hold them (``errors.as_declared``: 1, 1.0 and 1e0 are one float), and
what a set-up does not read is absent (omega only for pCTQL, the tutor only where one is asked). Not the session
count: session s is the same numbers in every set-up's store (``agents.session_rng``). Each setting's identity
decision is declared in spec.py; tests/test_spec.py holds this function to them, and tests/test_pinned_keys.py pins
the paper's keys.
"""

from __future__ import annotations

import hashlib
import json

from .agents import Setup

STORE_VERSION = 2  # 2: one part per session with manifests, no session count in the identity, floats as floats


def of(setup: Setup, seed: int, robustness: dict) -> dict:
    """Everything that changes a set-up's numbers, and nothing else (omega only for pCTQL, the tutor
    only where it is used). Not the session count: session s is the same numbers in every set-up's store."""
    d = {
        "store_version": STORE_VERSION, "agent": setup.agent,
        "reward": setup.reward.identity(setup.plant.gym_reward_weights),
        "plant": setup.plant.identity(),  # the pendulum's has no name
        "grid": setup.grid.named(),
        "eps_rl": setup.eps_rl, "gamma": setup.gamma, "alpha_scale": setup.alpha_scale,
        "episodes": setup.episodes, "steps": setup.steps, "eta_fraction": setup.eta_fraction,
        "n_minus": setup.n_minus, "seed": seed,
        "robustness": {**robustness, "perturbation": float(robustness["perturbation"])},
    }
    if setup.agent != "ql":
        d["tutor"] = {"k": list(setup.k), "eps_c": setup.eps_c}
        if setup.tutor != "linear":  # only the shaped tutors have these
            d["tutor"].update(kind=setup.tutor, switch_angle=setup.switch_angle)
            if setup.tutor == "energy":
                d["tutor"].update(pump_gain=setup.pump_gain, model=list(setup.believed))
    if setup.learner != "q":
        d["learner"] = setup.learner
    # the ablation's switches: in the identity only when not the default
    if setup.agent != "ql" and setup.tutor_action != "nearest":
        d["tutor"]["action"] = setup.tutor_action
    if setup.agent == "ctql" and setup.state_threshold != 0.0:
        d["state_threshold"] = setup.state_threshold
    if setup.q_init != 0.0:
        d["q_init"] = setup.q_init
    if setup.learner == "dqn":  # a network: no state grid, no tabular step size or initial value
        del d["alpha_scale"]
        d["grid"] = {"actions": d["grid"]["actions"]}
        d["dqn"] = setup.dqn.identity()
    if setup.agent == "pctql":
        d["omega"] = setup.omega
    return d


def key(setup: Setup, ident: dict) -> str:
    digest = hashlib.sha256(json.dumps(ident, sort_keys=True).encode()).hexdigest()[:12]
    omega = f"-w{setup.omega:g}" if setup.agent == "pctql" else ""
    learner = "" if setup.learner == "q" else f"-{setup.learner.replace('_', '')}"
    return f"{setup.agent}{learner}-{setup.reward.name}{omega}-{digest}"
