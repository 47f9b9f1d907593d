# The paper's first column put to the test (issue 26; studies/first_column/README.md): TD3 at
# 200K on the eight Gym tasks against the paper's TD3, and EBP against TD3 on Hopper-v5, where
# 32 of the 51.2 points of the paper's 200K gain are; and TD3 on Hopper-v4 (v3's reward on
# v5's simulation, README item 12), a version check in a suite of its own.
#
#   snakemake --cores 2 all --configfile studies/first_column/config.yaml
#
# The runs are the paper grid's own (config/paper.yaml): the same results folder, variant names,
# settings and budget folder (steps2000000-eval5000, one seed per job), paused at 200K
# (`until`, docs/checkpoint.md "Stages") with their checkpoints kept, so the paper's config
# later continues these folders to 1M and 2M instead of training them again. EBP is the paper's
# literal reading (cvae_q_z: encoder, the default: docs/ebp.md). The Hopper-v4 runs are not in
# config/paper.yaml and stay at 200K. `all` trains all 50 runs; Snakemake picks their order.
# Cost at paper widths, one core each: TD3 ~6 ms per update (45 runs x 175K updates: ~13-34
# core-hours with evaluation, depending on the machine), EBP 65-73 ms per update (5 runs x 190K
# updates: ~3.5-8 h each).

results: results/paper

train:
  threads: 1
  seeds_per_job: 1
  device: auto
  mem_mb: 8000
  runtime: 4320
  gpu: 0
  set: {}

analysis:
  smooth_window: 1
  last_k: 1

variants:
  td3: {algo: td3}
  ebp: {algo: ebp}

experiments:
  first_column_td3:
    description: TD3 at 200K on the eight Gym tasks against the paper's TD3 (Table tab:mojoco_res)
    variants: [td3]
    tasks: [HalfCheetah-v5, Ant-v5, Hopper-v5, Walker2d-v5, Humanoid-v5, BipedalWalker-v3, InvertedDoublePendulum-v5, InvertedPendulum-v5]
    seeds: [0, 1, 2, 3, 4]
    budget: {steps: 2000000, eval_every: 5000}
    until: 200000
    results_steps: [200000]
    paper_results: tables/paper/gym_results.csv
    tables: [results, results_vs_paper, gains]
    gains: {target: ebp, baseline: td3, versions: studies/first_column/v5_changes.csv, outside: studies/first_column/outside_td3.csv}
    figures: [learning_curves]
  first_column_ebp:
    description: EBP against TD3 on Hopper-v5 at 200K, where the paper's gain lives
    variants: [td3, ebp]
    tasks: [Hopper-v5]
    seeds: [0, 1, 2, 3, 4]
    budget: {steps: 2000000, eval_every: 5000}
    until: 200000
    results_steps: [200000]
    paper_results: tables/paper/gym_results.csv
    tables: [results, gains]
    gains: {target: ebp, baseline: td3, versions: studies/first_column/v5_changes.csv, outside: studies/first_column/outside_td3.csv}
    figures: [learning_curves]
  first_column_v4:
    description: TD3 on Hopper-v4, v3's reward on v5's simulation (the version check, README item 12), against the paper's Hopper TD3
    variants: [td3]
    tasks: [Hopper-v4]
    seeds: [0, 1, 2, 3, 4]
    budget: {steps: 2000000, eval_every: 5000}
    until: 200000
    results_steps: [200000]
    paper_results: tables/paper/gym_results.csv
    tables: [results, results_vs_paper]
    figures: [learning_curves]
