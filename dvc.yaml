# dvc repro                 rebuilds the paper's results stores and reports (Gym's integrator and forward Euler) and the
#                           small smoke variant
# dvc repro report@smoke    only the small variant: well under a minute
stages:
  sweep:
    foreach: [paper, paper_euler, smoke]
    do:
      cmd: >-
        python -m ctrl_exp -m experiment=${item} results_dir=outputs/store/${item}
        hydra.sweep.dir=outputs/multirun/dvc-${item} progress=false
      deps:
        # the whole package and its pinned dependencies: no hand-kept list of modules to forget one of
        - conf
        - ctrl_exp
        - pyproject.toml
      outs:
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
