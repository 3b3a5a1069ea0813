# Python logging in a job (Hydra's job_logging): the job's log file in its Hydra output folder gets everything from
# INFO up (what each set-up computes, its wall time, its result line, warnings); the terminal gets warnings on
# stderr only, so that stdout holds the command's result lines alone.
version: 1
formatters:
  console:
    format: '%(levelname)s: %(message)s'
  file:
    format: '[%(asctime)s][%(name)s][%(levelname)s] - %(message)s'
handlers:
  console:
    class: logging.StreamHandler
    formatter: console
    stream: ext://sys.stderr
    level: WARNING
  file:
    class: logging.FileHandler
    formatter: file
    filename: ${hydra.runtime.output_dir}/${hydra.job.name}.log
root:
  level: INFO
  handlers: [console, file]
disable_existing_loggers: false
