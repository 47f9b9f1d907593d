$schema: "https://json-schema.org/draft/2020-12/schema"
description: >
  The benchmark's workflow config (docs/workflow.md). Variants (an algorithm plus
  hyperparameter overrides) are defined once and referenced by name from experiments; an
  experiment is variants x tasks x seeds x a budget plus the tables and figures it feeds.
  What a schema cannot express (known algorithms, tasks and hyperparameter keys, known table
  and figure kinds, seed groups) is checked in workflow/rules/common.smk.
type: object
additionalProperties: false
required: [variants, experiments]

$defs:
  name:
    type: string
    pattern: "^[A-Za-z0-9][A-Za-z0-9._+-]*$"
  overrides:
    description: hyperparameter key -> value (checked against algorithms.registry)
    type: object
    additionalProperties:
      type: [number, string, boolean]
  labels:
    description: variant name -> legend / column label
    type: object
    additionalProperties: {type: string}

properties:
  results:
    description: folder all outputs go to (relative to the working directory)
    type: string
    default: results

  plugins:
    description: >
      folders holding plug-in algorithms (docs/own_algorithm.md), relative to the working
      directory (else to the repository); put on sys.path and on every job's PYTHONPATH, so a variant's
      `algo: package.module:Class` need not be installed
    type: array
    items: {type: string}
    default: []

  imports:
    description: >
      bundles (analysis/bundle.py, docs/results.md) whose runs stand in for local training: a
      run a bundle holds is never trained again; read in place, never unpacked
    type: array
    uniqueItems: true
    items: {type: string}
    default: []

  import_prefer:
    description: >
      when the same run differs between sources: the sources that win, first first ('local' or
      a bundle path of imports); without it such a run stops the workflow
    type: array
    uniqueItems: true
    items: {type: string}
    default: []

  import_longer_budgets:
    description: a bundle run with a larger `steps` but otherwise the same stands in, cut at the planned budget
    type: boolean
    default: false

  curves:
    description: >
      learning curves from elsewhere: descriptor YAML files (name, source, protocol, citation,
      csv; docs/results.md); an experiment's `curves` names the ones it shows
    type: array
    uniqueItems: true
    items: {type: string}
    default: []

  export:
    description: what `snakemake export` puts in results/export/bundle.zip (default everything)
    type: object
    additionalProperties: false
    default: {}
    properties:
      experiments: {type: array, items: {type: string}}
      variants: {type: array, items: {type: string}}
      tasks: {type: array, items: {type: string}}
      seeds: {type: array, items: {type: integer, minimum: 0}}
      licence: {type: string, default: MIT}

  train:
    type: object
    additionalProperties: false
    default: {}
    properties:
      threads:
        description: torch threads and cores of one train job (--threads)
        type: integer
        minimum: 1
        default: 1
      seeds_per_job:
        description: >
          seeds trained together in one process (the member axis); must divide the number of
          seeds of every (variant, task, budget). 1 on a CPU; 5 or 10 on a GPU.
        type: integer
        minimum: 1
        default: 1
      device:
        description: auto (CUDA when present), cpu, cuda, cuda:N
        type: string
        pattern: "^(auto|cpu|cuda(:[0-9]+)?)$"
        default: auto
      mem_mb:
        description: memory of one train job [MB] (resources mem_mb; SLURM --mem)
        type: integer
        minimum: 1
        default: 4000
      runtime:
        description: wall-clock limit of one train job [minutes] (resources runtime; SLURM --time)
        type: integer
        minimum: 1
        default: 1440
      gpu:
        description: GPUs per train job (resources gpu; SLURM --gpus); 0 = none
        type: integer
        minimum: 0
        default: 0
      gres:
        description: generic resources of one train job, e.g. "gpu:1" (SLURM --gres); "" = none
        type: string
        default: ""
      set:
        description: >
          overrides for every variant whose algorithm has the key (e.g. smaller widths);
          a variant's own `set` and the experiment's budget win over these
        $ref: "#/$defs/overrides"
        default: {}

  analysis:
    type: object
    additionalProperties: false
    default: {}
    properties:
      smooth_window:
        description: centred moving average over this many evaluations (1 = raw curves)
        type: integer
        minimum: 1
        default: 1
      last_k:
        description: rliable final score of a run = mean of its last k evaluations
        type: integer
        minimum: 1
        default: 1
      target:
        description: >
          the variant whose probability of improvement over every other is shown, or a list
          of them (one row of panels each, e.g. [ebp, my-plugin])
        type: [string, array]
        items: {type: string}
        default: ebp
      poi_reps:
        type: integer
        minimum: 1
        default: 2000
      aggregate_reps:
        type: integer
        minimum: 1
        default: 50000
      profile_reps:
        type: integer
        minimum: 1
        default: 2000
      seed:
        description: numpy seed set before every rliable bootstrap
        type: integer
        default: 0
      reference_scores:
        description: min/max score per task for normalised scores (rliable aggregates, profiles)
        type: string
        default: tables/paper/reference_scores.csv
      claims:
        description: the paper's claims and their verdict rules (the claims table, docs/claims.md)
        type: string
        default: tables/paper/claims.yaml
      styles:
        description: >
          fixed styles for names (variants, plug-ins, outside curves) in every figure:
          name -> {color, linestyle}; others follow analysis/style.py's stable rule
        type: object
        additionalProperties:
          type: object
          additionalProperties: false
          properties:
            color: {type: string}
            linestyle: {type: string}
        default: {}
      hyperparameter_labels:
        $ref: "#/$defs/labels"
        default: {}

  variants:
    description: variant name -> {algo, set, label}
    type: object
    minProperties: 1
    propertyNames: {$ref: "#/$defs/name"}
    additionalProperties:
      type: object
      additionalProperties: false
      required: [algo]
      properties:
        algo:
          description: a name of algorithms.registry.ALGORITHMS
          type: string
        set:
          $ref: "#/$defs/overrides"
          default: {}
        label:
          description: "legend label (default the display name of the algorithm, or the variant name)"
          type: string

  experiments:
    type: object
    minProperties: 1
    propertyNames: {$ref: "#/$defs/name"}
    additionalProperties:
      type: object
      additionalProperties: false
      required: [variants, tasks, seeds, budget]
      properties:
        description:
          type: string
        variants:
          type: array
          minItems: 1
          uniqueItems: true
          items: {type: string}
        tasks:
          type: array
          minItems: 1
          uniqueItems: true
          items: {type: string}
        seeds:
          type: array
          minItems: 1
          uniqueItems: true
          items: {type: integer, minimum: 0}
        budget:
          type: object
          additionalProperties: false
          required: [steps, eval_every]
          properties:
            steps: {type: integer, minimum: 1}
            eval_every: {type: integer, minimum: 1}
            start_steps:
              description: "overrides the start_steps of every variant (default: each algorithm's own)"
              type: integer
              minimum: 0
            eval_episodes:
              type: integer
              minimum: 1
        tables:
          description: "kinds: results, results_vs_paper, runtime, mechanism, mechanism_vs_default"
          type: array
          uniqueItems: true
          items: {type: string}
          default: []
        figures:
          description: >
            kinds: learning_curves, ablation, toy_profile, q_values, mechanism (per experiment);
            probability_of_improvement, aggregate_metrics, performance_profiles, sample_efficiency (pooled over
            every experiment that lists them)
          type: array
          uniqueItems: true
          items: {type: string}
          default: []
        labels:
          $ref: "#/$defs/labels"
          default: {}
        results_steps:
          description: steps of the results table (default [budget.steps])
          type: array
          minItems: 1
          items: {type: integer, minimum: 0}
        paper_results:
          description: the paper's results (tables/paper/gym_results.csv) for results_vs_paper
          type: string
        runtime_paper:
          description: the paper's runtime table (tables/paper/runtime.csv) for the runtime table
          type: string
        q_variant:
          description: the EBP variant of the q_values figure (default the first ebp/ebp_ddpg variant)
          type: string
        curves:
          description: names of outside curve sets (top-level `curves`) shown beside the variants
          type: array
          uniqueItems: true
          items: {type: string}
          default: []
