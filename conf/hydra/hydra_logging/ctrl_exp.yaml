# Hydra's own log lines (the launcher's "[HYDRA] #3 : agent=ctql ..." of a multirun): Hydra's default format, on
# stderr instead of stdout, so that stdout holds the command's result lines alone (as job_logging/ctrl_exp.yaml
# keeps a job's warnings on stderr): `python -m ctrl_exp -m ... > results.txt` keeps one line per set-up.
version: 1
formatters:
  simple:
    format: "[%(asctime)s][HYDRA] %(message)s"
handlers:
  console:
    class: logging.StreamHandler
    formatter: simple
    stream: ext://sys.stderr
root:
  level: INFO
  handlers: [console]
disable_existing_loggers: false
