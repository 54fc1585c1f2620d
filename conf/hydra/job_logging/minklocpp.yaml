# Hydra's default job logging (console + <run>/<task>.log), with the log file held until the command has
# checked and claimed its run directory (minklocpp.tasks.launch.RunLogHandler): a refused launch never
# writes into the log of the folder it was refused. Every primary config selects it; hydra/job_logging=disabled
# (or any other of Hydra's) replaces it as usual.
version: 1
formatters:
  simple:
    format: '[%(asctime)s][%(name)s][%(levelname)s] - %(message)s'
handlers:
  console:
    class: logging.StreamHandler
    formatter: simple
    stream: ext://sys.stdout
  file:
    class: minklocpp.tasks.launch.RunLogHandler
    formatter: simple
    filename: ${hydra.runtime.output_dir}/${hydra.job.name}.log
root:
  level: INFO
  handlers: [console, file]

disable_existing_loggers: false
