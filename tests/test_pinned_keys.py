"""The store keys of the paper's set-ups (and of the cart-pole's and the DQN presets'), pinned: a change of identity
is a deliberate, visible change (bump identity.STORE_VERSION and say so in docs/store.md), never an accident. Each key
is the hash of everything that changes the set-up's numbers (identity.of), so a wrong key either recomputes what is
stored or, worse, serves a stored result for another set-up."""

import pytest
from hydra import compose, initialize_config_dir

from ctrl_exp import identity
from ctrl_exp.config import CONF_DIR, build_setup, options, setup_configs

# store version 2, computed by this commit's `dvc repro` (outputs/store/paper, outputs/store/paper_euler)
PINNED = {
    "paper": ["ctql-distance-5fd08d794540", "pctql-distance-w0.001-584369d314c7", "pctql-distance-w0.005-d60de9c1a2b8",
              "pctql-distance-w0.01-366441b42c73", "pctql-distance-w0.05-23526d01af92",
              "pctql-distance-w0.1-cd4cbf10851c", "pctql-gym-w0.001-c41448e0171d", "pctql-gym-w0.005-67f2014ab179",
              "pctql-gym-w0.01-9db6efa5485b", "pctql-gym-w0.05-603161521a7f", "pctql-gym-w0.1-1d6599be9b79",
              "ql-distance-d73099eba1fc", "ql-gym-957f6d68dcae"],
    "paper_euler": ["ctql-distance-7ff1c9a55c96", "pctql-distance-w0.001-10ae625df81d",
                    "pctql-distance-w0.005-ea7255b262bb", "pctql-distance-w0.01-9ae41c550310",
                    "pctql-distance-w0.05-da9418e370e8", "pctql-distance-w0.1-17001e56e55f",
                    "pctql-gym-w0.001-98cea320840d", "pctql-gym-w0.005-0b0cc036fecc", "pctql-gym-w0.01-2386d9257494",
                    "pctql-gym-w0.05-b611f8b794f0", "pctql-gym-w0.1-d4404b53d307", "ql-distance-d4a248b39175",
                    "ql-gym-172fb98e3ad3"],
    # the cart-pole study (its grid of 16 set-ups), and the first job of each DQN preset (their sweeps are Hydra's):
    # pinned on 2026-12-25 from this code, store version 2
    "cartpole": ["ctql-expectedsarsa-gym-efef4b2bebfc", "ctql-gym-a7deadc7d5d5", "ctql-gym-aee35fa3c51c",
                 "ctql-sarsa-gym-3cf0ec8fa871", "pctql-distance-w0.05-a210be253362",
                 "pctql-expectedsarsa-gym-w0.01-3ccf97e06e27", "pctql-expectedsarsa-gym-w0.05-bcc780711baf",
                 "pctql-gym-w0.01-776475d4db35", "pctql-gym-w0.05-300ac47d6336", "pctql-gym-w0.05-e6606c12f45d",
                 "pctql-sarsa-gym-w0.01-d0d77c0bf8bd", "pctql-sarsa-gym-w0.05-b9ba864378b3", "ql-distance-64242fedb555",
                 "ql-expectedsarsa-gym-17c38d916971", "ql-gym-19172b9750c0", "ql-sarsa-gym-439c5d4782c8"],
    "ctdqn": ["pctql-dqn-distance-w0.01-eb1c466d26a2"],
    "ctdqn_cartpole": ["pctql-dqn-gym-w0.01-f497994b654c"],
}


@pytest.mark.parametrize("experiment", sorted(PINNED))
def test_the_paper_set_ups_have_their_pinned_store_keys(experiment):
    overrides = [f"experiment={experiment}"]
    with initialize_config_dir(config_dir=str(CONF_DIR), version_base="1.3"):
        configs = setup_configs(compose(config_name="config", overrides=overrides), overrides)
    o = options(configs[0])
    keys = sorted(identity.key(s, identity.of(s, o.seed, o.robustness)) for s in map(build_setup, configs))
    assert keys == PINNED[experiment]
    assert identity.STORE_VERSION == 2
