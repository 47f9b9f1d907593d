# Snakemake 9 workflow profile: run the benchmark's jobs through SLURM
# (snakemake-executor-plugin-slurm, tested with 2.8.0 against Slurm 22.05).
#
#   snakemake --workflow-profile workflow/profiles/slurm --configfile config/paper.yaml
#
# Every key is a Snakemake command-line option without its leading dashes; anything here can
# be overridden on the command line (e.g. `--jobs 500`, `--set-resources train:gpu=1`).
# See docs/slurm.md for the paper grid on a real cluster and for the single-node CI cluster
# (scripts/slurm_cluster.sh).

executor: slurm

# At most this many SLURM jobs queued or running at once.
jobs: 100
# Output files can appear late on a network file system.
latency-wait: 60
# A failed job is resubmitted this many times (the `attempt` variable counts them).
retries: 2
# Let SLURM itself put a job back in the queue when its node fails or it is preempted
# (sbatch --requeue). Clusters that forbid requeueing: pass --slurm-no-requeue instead.
slurm-requeue: true
# One failed run (a diverged seed, a node failure) must not stop the rest of the grid.
keep-going: true
rerun-incomplete: true
# as profiles/default (not read when this profile is named): no params trigger; the plan
# checks finished runs against the config (docs/workflow.md)
rerun-triggers: [mtime, input, code, software-env]
printshellcmds: true

# Without an accounting database (AccountingStorageType=accounting_storage/none, as on the
# single-node cluster) sacct is useless and the plugin must poll squeue, which sees a finished
# job for MinJobAge seconds (scripts/slurm_cluster.sh sets 600). The plugin itself switches
# back to sacct when sacct exists and MinJobAge < 3 x the first status-check delay, so on a
# cluster with accounting and a short MinJobAge this setting is harmless.
slurm-status-command: squeue
# First status check this many seconds after a submission and after each finished job; it
# grows by 10 s per check that finds nothing finished, up to 180 s (plugin default: 40).
slurm-init-seconds-before-status-checks: 10
# Keep the per-job SLURM logs (.snakemake/slurm_logs/rule_<name>/...) also of jobs that
# succeeded: they hold the per-seed timings (they are deleted after 10 days anyway).
slurm-keep-successful-logs: true

# Resources of every job unless its rule or `set-resources` below says otherwise. These are
# sized for the light rules: tables (table_*), figures (figure_*), aggregation, which read
# CSVs and take seconds to minutes.
default-resources:
  slurm_partition: main     # your cluster's CPU partition (`sinfo -s` lists them)
  # slurm_account: myproject  # needed on most real clusters (`sacctmgr show assoc user=$USER`)
  runtime: 30               # minutes (SLURM --time)
  mem_mb: 2000              # SLURM --mem
  cpus_per_task: threads    # = the rule's `threads:` (1 for table_*/figure_*)

# Per-rule resources. What is set here overrides the rule's own `resources:` (and a rule name
# missing from the workflow is ignored, so rules can be listed before they exist).
set-resources:
  # One `train` job trains `train.seeds_per_job` seeds of one (variant, task) in a single
  # process (the member axis, docs/design.md). Its memory, wall-clock limit and GPUs come from
  # the workflow config's `train:` section (mem_mb, runtime, gpu, gres; see
  # config/paper.yaml and docs/slurm.md), which the train rule turns into its resources, so
  # they are deliberately NOT set here: setting them here would override the config.
  train:
    cpus_per_task: threads  # = train.threads (torch threads of the job)
    # On a cluster whose GPUs sit in their own partition, send train jobs there:
    # slurm_partition: gpu
    # and ask for the GPUs in the config (train: {gpu: 1, device: cuda, seeds_per_job: 10})
    # or, without editing the config, on the command line:
    #   --set-resources train:gpu=1 train:slurm_partition=gpu --config ...
    # Clusters that want `--gres=gpu:<type>:1` instead of `--gpus=1`: train.gres ("gpu:a100:1"),
    # or here `gres: "gpu:a100:1"`; a GPU model for `--gpus=<model>:N`: `gpu_model: a100`.
