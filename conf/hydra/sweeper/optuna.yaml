# hydra/sweeper=optuna: an Optuna search of the set-up (docs/search.md), spelled as Hydra's Optuna sweeper. The
# multirun's swept keys (omega='tag(log, interval(0.001, 0.2))', x=choice(a, b), x=a,b, range(a, b)) and the params
# below are its search space; the multirun runs one job, the search. null: the config's own search.* value.
_target_: hydra_plugins.ctrl_exp_launcher.search_sweeper.SearchSweeper
n_trials: null     # search.trials
objectives: null   # search.objectives: [E_t], [goal_share] or both
sampler: null      # search.sampler: tpe, random, nsga2
seed: null         # search.seed
confirm: null      # search.confirm
params: {}         # more of the search space: key -> range (what the command line sweeps wins)
