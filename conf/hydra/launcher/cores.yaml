# joblib on this machine's cores (the default launcher of a multirun)
defaults:
  - joblib
n_jobs: -1
