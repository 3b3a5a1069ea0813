# ctrl-exp: one set-up (or a grid of them) of Control-Tutored Q-learning on the pendulum.
# Defaults reproduce the paper (docs/model.md). Every key here is a command-line override.
defaults:
  - agent: pctql
  - learner: q
  - reward: distance
  - tutor: paper
  - metrics: default
  - env: pendulum      # after tutor and metrics: a plant's file picks its own (env/cartpole.yaml)
  - _self_
  - experiment: null
  - override hydra/launcher: cores
  - override hydra/job_logging: ctrl_exp  # log file per job; warnings on stderr, results alone on stdout
  - override hydra/hydra_logging: ctrl_exp  # Hydra's own lines (a multirun's jobs) on stderr too

omega: 0.01          # pCTQL: probability of the tutor's nominal action, in [0, 1 - tutor.eps_c]
sessions: 10         # S: independent sessions per set-up; stored one by one: sessions=20 after 10 computes 10-19;
                     # auto: batches of sequential.batch until every comparison is decided (docs/sequential.md)
episodes: 10000      # E: episodes per session
steps: 400           # N: steps per episode
seed: 0              # base seed; session s draws from SeedSequence([seed, s]) in every set-up
results_dir: outputs/results
force: false         # recompute set-ups already in the store (the sessions asked for; stored parts beyond are dropped)
baseline: true       # also compute each tutored set-up's untutored baseline (QL for CTQL), stored once
memory_fraction: 0.5 # a command that would need more of the machine's memory is refused before it starts
verify: false        # check every stored part's sha256 against its manifest before reusing it (sizes: always)
jobs: null           # workers for the sessions of this job; null = as many cores as the work pays for (one per
                     # ~1 s of estimated computing), -1 = all cores, N = N (in a multirun: hydra.launcher.n_jobs)
progress: true

learning:
  gamma: 0.97
  alpha_scale: 1000.0   # alpha_e = (1 + e / alpha_scale)^(-1/2)
  q_init: 0.0           # every Q-value at the start of a session (the paper: 0)

sequential:           # sessions=auto: looks after every batch, O'Brien-Fleming-type alpha spending (docs/sequential.md)
  batch: 5              # sessions per set-up added before each look
  maximum: 50           # sessions per set-up at the last look
  alpha: 0.05           # the type I error of each comparison over all its looks (two-sided)
  beta: 0.2             # the futility bound plans for power 1 - beta ...
  effect: 1.0           # ... at this standardised difference (Hedges' g)
  metrics: [E_t, J_avg] # the comparisons of each tutored set-up with its baseline

search:               # an Optuna search instead of a grid (docs/search.md): trials > 0 searches search.space
  trials: 0             # trials, each a set-up of its own in the store; 0: no search
  space: {}             # config key: range, e.g. ++search.space.omega='tag(log, interval(0.001, 0.2))'
  objectives: [E_t]     # E_t (minimised; a censored session counts E + 1), goal_share (maximised); two: a Pareto front
  sampler: tpe          # tpe, random, nsga2 (Optuna's, seeded with search.seed)
  sampler_options: {}   # further arguments of the sampler, e.g. +search.sampler_options.n_startup_trials=5
  seed: 0
  confirm: 10           # fresh sessions (S ... S + confirm - 1) measuring the best set-up again; 0: none

robustness:
  setups: 1000          # Latin-hypercube set-ups for the control evaluation; 0 switches it off
  seed: 2022
  perturbation: 0.05    # m and l within +- this fraction of nominal

discretization:         # null = the paper's non-uniform grid (docs/model.md#grid); else increasing lists
  angles: null          # from -pi to pi, both included (one cell)
  velocities: null
  actions: null

grid: null              # a list of set-ups {agent, reward, omega} for this job (experiment presets)
cell: null              # run only grid[cell] (presets sweep it so that the launcher spreads the grid)

hydra:
  run:
    dir: outputs/hydra/${now:%Y-%m-%d_%H-%M-%S}
  sweep:
    dir: outputs/multirun/${now:%Y-%m-%d_%H-%M-%S}
    subdir: ${hydra.job.num}
  job:
    chdir: false
  help:  # --help: Hydra's page (the groups, then this config) under this app's name
    app_name: ctrl-exp
    header: |
      ctrl-exp: Q-learning, alone (QL) or tutored by a controller (CTQL, pCTQL), for one set-up or a grid of them.
      One set-up: ctrl-exp key=value ...; a grid or a sweep: ctrl-exp -m ...; the model is docs/model.md.
