# Overrides of the DVC pipeline's runs (dvc.yaml), one Hydra override each: `dvc exp run -S sessions=2 report@smoke`
# runs the smoke pipeline with sessions=2. null = the item's own value (conf/experiment/<item>.yaml, else
# conf/config.yaml). Any other key of conf/: `dvc exp run -S +key=value` (e.g. -S +tutor.eps_c=0.05).
# The grid presets set agent, reward and omega per set-up: those three cannot be set here.
# Keep every value null in a commit: the committed pipeline is the paper's (and the smoke variant's) as preset.
sessions: null       # S
episodes: null       # E
steps: null          # N
seed: null
learner: null        # a config group: q, sarsa, expected_sarsa, dqn (the deep extra)
learning:
  gamma: null
  alpha_scale: null
metrics:
  eta_fraction: null
  n_minus: null
robustness:
  setups: null
  seed: null
  perturbation: null
env:
  integrator: null   # semi_implicit (Gym's) or euler
  m: null
  l: null
