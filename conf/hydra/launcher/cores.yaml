# ctrl-exp's launcher on this machine's cores (the default of a multirun): the jobs run in turn in the launching
# process, the sessions of all of them in one pool of n_jobs worker processes (hydra_plugins/ctrl_exp_launcher)
_target_: hydra_plugins.ctrl_exp_launcher.cores_launcher.CoresLauncher
n_jobs: null   # workers: null = as many as the sessions' work pays for (one per ~1 s of estimated computing,
               # at most every core: a tiny sweep on one); -1 = every core; N = N
