# dvc repro                 rebuilds the paper's results store and report (and the small smoke variant)
# dvc repro report@smoke    only the small variant: well under a minute
stages:
  sweep:
    foreach: [paper, smoke]
    do:
      cmd: >-
        python -m ctrl_exp -m experiment=${item} results_dir=outputs/store/${item}
        hydra.sweep.dir=outputs/multirun/dvc-${item} progress=false
      deps:
        - conf/config.yaml
        - conf/agent
        - conf/reward
        - conf/env
        - conf/tutor
        - conf/experiment/${item}.yaml
        - ctrl_exp/__main__.py
        - ctrl_exp/agents.py
        - ctrl_exp/config.py
        - ctrl_exp/errors.py
        - ctrl_exp/evaluation.py
        - ctrl_exp/grid.py
        - ctrl_exp/kernel.py
        - ctrl_exp/metrics.py
        - ctrl_exp/plant.py
        - ctrl_exp/preflight.py
        - ctrl_exp/runner.py
        - ctrl_exp/store.py
        - ctrl_exp/tutor.py
      outs:
        - outputs/store/${item}
  report:
    foreach: [paper, smoke]
    do:
      cmd: python -m ctrl_exp.report results_dir=outputs/store/${item} report_dir=reports name=${item}
      deps:
        - outputs/store/${item}
        - conf/report.yaml
        - ctrl_exp/report.py
        - ctrl_exp/stats.py
        - ctrl_exp/metrics.py
        - ctrl_exp/deviations.py
        - ctrl_exp/templates
      outs:
        - reports/${item}.html
        - reports/${item}
