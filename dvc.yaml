# dvc repro                 rebuilds the paper's results stores and reports (Gym's integrator and forward Euler) and the
#                           small smoke variant
# dvc repro report@smoke    only the small variant: well under a minute (plus the kernel's first compilation)
# dvc exp run -S sessions=2 report@smoke
#                           an experiment: params.yaml's keys are Hydra overrides of the runs (see params.yaml)
# dvc params diff, dvc metrics show|diff, dvc plots show|diff, dvc exp show: see docs/dvc.md
stages:
  sweep:
    foreach: [paper, paper_euler, smoke]
    do:
      # python -m ctrl_exp ... plus params.yaml's non-null keys as overrides (ctrl_exp/pipeline.py)
      cmd: >-
        python -m ctrl_exp.pipeline -m experiment=${item} results_dir=outputs/store/${item}
        hydra.sweep.dir=outputs/multirun/dvc-${item} progress=false
      params:
        - params.yaml:                   # every key: the overrides of a DVC experiment (null: not overridden)
        - conf/config.yaml: [sessions, episodes, steps, seed, learning, robustness]
        - conf/metrics/default.yaml:     # eta_fraction, n_minus
        - conf/experiment/${item}.yaml:  # every key of the preset: sizes, grid
      deps:
        # the whole package (with its Hydra launcher) and its pinned dependencies: no hand-kept list of modules
        - conf
        - ctrl_exp
        - hydra_plugins
        - pyproject.toml
      outs:
        # the set-up folders; the store's .provenance/ (timings, host, commit) and .locks/ are in .dvcignore
        - outputs/store/${item}
  report:
    foreach: [paper, paper_euler, smoke]
    do:
      cmd: python -m ctrl_exp.report results_dir=outputs/store/${item} report_dir=reports name=${item}
      deps:
        - outputs/store/${item}
        - conf/report.yaml
        - ctrl_exp
        - pyproject.toml
      outs:
        - reports/${item}.html
        - reports/${item}
      # small files committed with dvc.lock (cache: false; .gitignore lets them in), so that other revisions
      # and experiments have them: E_t, J_avg, J_avg,t per set-up; learning curves; the same per set-up
      metrics:
        - reports/${item}.metrics.json:
            cache: false
      plots:
        - reports/${item}.curves.csv:
            cache: false
            template: ctrl_exp_curves    # .dvc/plots/ctrl_exp_curves.json: a line per set-up, a panel per reward
            x: episode
            y: J
            x_label: episode
            y_label: J_e, moving average over 100 episodes of the mean over sessions
            title: Learning curves
        - reports/${item}.setups.csv:
            cache: false
            template: ctrl_exp_setups    # .dvc/plots/ctrl_exp_setups.json: mean and 95% interval per set-up
            x: mean
            y: setup
            x_label: mean over sessions (95% bootstrap interval)
            y_label: set-up
            title: E_t, J_avg and J_avg,t per set-up
