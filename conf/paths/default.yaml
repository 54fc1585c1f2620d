# All paths; relative ones are relative to the directory you run from.
root_dir: ${oc.env:MINKLOCPP_ROOT,.}
# datasets (the synthetic benchmark is generated here on first use)
data_dir: ${oc.env:MINKLOCPP_DATA,${paths.root_dir}/data}
# runs: logs/<task>/runs/<date>/ (checkpoints, tensorboard, results.json, ...)
log_dir: ${oc.env:MINKLOCPP_LOGS,${paths.root_dir}/logs}
output_dir: ${hydra:runtime.output_dir}
