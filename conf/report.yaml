# python -m ctrl_exp.report: the results store -> reports/<name>.html (+ tables in reports/<name>/)
defaults:
  - override hydra/job_logging: ctrl_exp  # warnings on stderr and in the log file; the result on stdout
  - _self_

results_dir: outputs/results
report_dir: reports
name: null       # null = the results folder's name
select: null     # null = every set-up; else glob patterns on set-up folder names, e.g. [ql-*, pctql-gym-*]
title: null
sessions: null   # null = every stored session of each set-up; N = the first N of each (a set-up with fewer is refused)
curves: null     # null = every set-up in the learning-curve figures; else glob patterns, e.g. [ql-*, ctql-*, pctql-*-w0.01-*]
figures: null    # null = every figure; else a name or a list of names among [tutor_effects, tutor_study,
                 # curves, tutor_used, learning, control, robustness, trajectories]; [] = none: the tables alone,
                 # in a fraction of the time (the page names the figures left out)

hydra:
  run:
    dir: outputs/hydra/report-${now:%Y-%m-%d_%H-%M-%S}
  output_subdir: null
  job:
    chdir: false
  help:  # --help: this config alone (the report takes no config groups)
    app_name: ctrl-exp-report
    header: |
      ctrl-exp-report: a results store -> reports/<name>.html, its tables in reports/<name>/, and reports/index.html.
    template: |
      ${hydra.help.header}
      == Config ==
      Override any key (key=value), e.g. results_dir=outputs/store/paper name=paper figures=[curves,learning]

      $CONFIG

      ${hydra.help.footer}
