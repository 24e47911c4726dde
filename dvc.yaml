# The study as a DVC pipeline: per (task, action space, seed) train -> eval_sim -> eval_real ->
# replay -> metrics, and the gap budget (gap) beside them, then one report. `dvc repro` reruns only what changed (code, conf/, params).
# Budgets and the study's extent are in params.yaml. The commands call `python`: activate the
# project's environment first (`source .venv/bin/activate`).
stages:
  train:
    matrix:
      task: ${study.tasks}
      action_space: ${study.action_spaces}
      seed: ${study.seeds}
    cmd: >-
      python -m pipeline.stages.train task=${item.task} action_space=${item.action_space} seed=${item.seed}
      paths.root=${study.root} tracking.enabled=${study.tracking} train.progress=log ${study.overrides}
    deps:
      - pipeline
      - conf
    params:
      - study.overrides
    outs:
      - ${study.root}/runs/${item.task}/${item.action_space}/seed${item.seed}/checkpoint.pt
    plots:
      - ${study.root}/runs/${item.task}/${item.action_space}/seed${item.seed}/train.csv:
          cache: false
          x: frames
          y: er_mean

  eval_sim:
    matrix:
      task: ${study.tasks}
      action_space: ${study.action_spaces}
      seed: ${study.seeds}
    cmd: >-
      python -m pipeline.stages.eval_sim task=${item.task} action_space=${item.action_space} seed=${item.seed}
      paths.root=${study.root} tracking.enabled=${study.tracking} ${study.overrides}
    deps:
      - pipeline
      - conf
      - ${study.root}/runs/${item.task}/${item.action_space}/seed${item.seed}/checkpoint.pt
    params:
      - study.overrides
    outs:
      - ${study.root}/runs/${item.task}/${item.action_space}/seed${item.seed}/eval_sim.parquet

  eval_real:
    matrix:
      task: ${study.tasks}
      action_space: ${study.action_spaces}
      seed: ${study.seeds}
    cmd: >-
      python -m pipeline.stages.eval_real task=${item.task} action_space=${item.action_space} seed=${item.seed}
      paths.root=${study.root} tracking.enabled=${study.tracking}
      real.select_top_k=${study.select_top_k} real.select_seeds=[0,1,2,3,4] ${study.overrides}
    deps:
      - pipeline
      - conf
      - ${study.root}/runs/${item.task}/${item.action_space}/seed${item.seed}/checkpoint.pt
      # Every seed's training log: the best select_top_k of them go to the real robot. The paper's
      # protocol has 5 seeds; study.seeds in params.yaml must be 0..4 (tests/integration check it).
      - ${study.root}/runs/${item.task}/${item.action_space}/seed0/train.csv
      - ${study.root}/runs/${item.task}/${item.action_space}/seed1/train.csv
      - ${study.root}/runs/${item.task}/${item.action_space}/seed2/train.csv
      - ${study.root}/runs/${item.task}/${item.action_space}/seed3/train.csv
      - ${study.root}/runs/${item.task}/${item.action_space}/seed4/train.csv
    params:
      - study.select_top_k
      - study.overrides
    outs:
      - ${study.root}/runs/${item.task}/${item.action_space}/seed${item.seed}/eval_real.parquet

  replay:
    matrix:
      task: ${study.tasks}
      action_space: ${study.action_spaces}
      seed: ${study.seeds}
    cmd: >-
      python -m pipeline.stages.replay task=${item.task} action_space=${item.action_space} seed=${item.seed}
      paths.root=${study.root} tracking.enabled=${study.tracking} ${study.overrides}
    params:
      - study.overrides
    deps:
      - pipeline
      - conf
      - ${study.root}/runs/${item.task}/${item.action_space}/seed${item.seed}/eval_real.parquet
    outs:
      - ${study.root}/runs/${item.task}/${item.action_space}/seed${item.seed}/replay.parquet

  gap:
    matrix:
      task: ${study.tasks}
      action_space: ${study.action_spaces}
      seed: ${study.seeds}
    cmd: >-
      python -m pipeline.stages.gap task=${item.task} action_space=${item.action_space} seed=${item.seed}
      paths.root=${study.root} tracking.enabled=${study.tracking}
      real.select_top_k=${study.select_top_k} real.select_seeds=[0,1,2,3,4] real.gap_top_k=${study.gap_top_k} ${study.overrides}
    deps:
      - pipeline
      - conf
      - ${study.root}/runs/${item.task}/${item.action_space}/seed${item.seed}/checkpoint.pt
      # Like eval_real: only the best seeds by final reward are evaluated.
      - ${study.root}/runs/${item.task}/${item.action_space}/seed0/train.csv
      - ${study.root}/runs/${item.task}/${item.action_space}/seed1/train.csv
      - ${study.root}/runs/${item.task}/${item.action_space}/seed2/train.csv
      - ${study.root}/runs/${item.task}/${item.action_space}/seed3/train.csv
      - ${study.root}/runs/${item.task}/${item.action_space}/seed4/train.csv
    params:
      - study.select_top_k
      - study.gap_top_k
      - study.overrides
    outs:
      - ${study.root}/runs/${item.task}/${item.action_space}/seed${item.seed}/gap.csv
    metrics:
      - ${study.root}/runs/${item.task}/${item.action_space}/seed${item.seed}/gap.json:
          cache: false

  metrics:
    matrix:
      task: ${study.tasks}
      action_space: ${study.action_spaces}
      seed: ${study.seeds}
    cmd: >-
      python -m pipeline.stages.metrics task=${item.task} action_space=${item.action_space} seed=${item.seed}
      paths.root=${study.root} tracking.enabled=${study.tracking} ${study.overrides}
    params:
      - study.overrides
    deps:
      - pipeline
      - conf
      - ${study.root}/runs/${item.task}/${item.action_space}/seed${item.seed}/eval_sim.parquet
      - ${study.root}/runs/${item.task}/${item.action_space}/seed${item.seed}/replay.parquet
    metrics:
      - ${study.root}/runs/${item.task}/${item.action_space}/seed${item.seed}/metrics.json:
          cache: false

  report:
    cmd: python -m pipeline.stages.report paths.root=${study.root}
    deps:
      - pipeline/report
      - ${study.root}/runs
    outs:
      - ${study.root}/report
