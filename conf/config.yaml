# reachfcn: one run = the DAG scene -> grasps -> ik -> prune -> plan_check -> render -> encode [+ path] -> train ->
# evaluate (path: the default model's path channels, one artifact a scene).
# Groups below pick one option per axis; `+experiment=<name>` adds an experiment's deltas on top.
defaults:
  - reachfcn_schema  # the typed schema (pipeline/schema.py): every value checked where the config is composed
  - _self_
  - corpus: mugs_bowls
  - environment: tabletop
  - robot: panda
  - camera: default
  - render: pybullet
  - noise: none
  - planner: snap
  - collision: fast
  - model: fcn_pixel  # the FCN with a per-pixel path (docs/experiments.md); model=vgg16_fcn is the seed's
  - baseline: none  # none | blind (depth zeroed) | context_free (1x1 convolutions only) | context_free_path (and the path channels)
  - scale: cpu
  - executor: processes  # one worker process per core: label tasks are Python-heavy, threads share the GIL

name: default
seed: 0
device: cpu  # cpu | cuda: where IK and training run (never part of a key for the label stages)

store:
  root: ${hydra:runtime.cwd}/store  # a folder, or an fsspec URL every worker reaches (s3://bucket/prefix, ...)
  storage_options: {}  # passed to fsspec for a URL root (credentials come from the usual environment)
  verify: true  # re-hash a cached artifact before a computing task reads it; a corrupt one is moved aside and
  #               recomputed. Cached artifacts nothing reads get a cheap check (metadata, no array read)
  audit: false  # true: re-hash every cached artifact, read or not (a full check of the store)
  clean_tmp_after_s: 3600  # remove temp leftovers (.tmp-*) of killed runs older than this; null keeps them

scene:
  n_objects: 3
  # n_train / n_val / n_test come from the scale group; validation scenes (train-split objects)
  # follow the training scenes and calibrate the safety threshold

grasps:
  max_proposals: null  # cap per scene (a seeded subset), null = every proposal
  opening: 0.08
  n_theta: 8
  friction_coefficient: 0.5

ik:
  max_iterations: 60
  position_tolerance: 0.005
  rotation_tolerance: 0.05
  restarts: 8
  seed: 0  # of the restart sequence, the same for every scene (a label is a function of its scene)

loss:
  alpha: 0.25
  gamma: 2.0
  targeted: true  # false: focal loss over every pixel (the seed's ablation)

train:
  max_epochs: 10
  batch_size: 5
  lr: 0.01
  momentum: 0.9
  # 3e-3 since session 9 (1e-4 before). On varied_tabletop at 1,200 scenes, paired at the same seeds, AUROC
  # 85.3 / 88.0 (1e-4) -> 89.7 / 90.4 (1e-3) -> 91.7 / 92.2 (3e-3); unseen bowls gain most. tabletop_mugs and
  # tabletop_3dnet are unchanged within their spread (docs/experiments.md, session 9).
  weight_decay: 0.003
  # The rate annealed to 0 over the epochs (cosine) since session 31; constant before. Level with constant at
  # 300-1,200 scenes over replicates (varied_tabletop 94.3 / 95.5 / 95.8 at 300 / 600 / 1,200 both ways;
  # tabletop_mugs 300 96.5 against 96.6; the main job 96.5 / 99.6 / 91.6 against 96.6 / 99.8 / 91.9) with a smaller
  # spread between replicates, the baselines' too; at 2,400 scenes it removes the last epoch's drift (varied_tabletop
  # full 96.4 against 95.2, its per-pixel twin 96.4 against 91.9 / 94.2; docs/experiments.md, sessions 30-31).
  # `train.lr_schedule=constant`: the runs before.
  lr_schedule: cosine

evaluate:
  threshold: 0.5
  target_safety: 0.95  # calibrated threshold: the validation scenes pick the lowest threshold reaching it
  min_predicted: 50  # a calibrated threshold predicts at least this many validation proposals reachable
  confidence_z: 1.645  # ... and the one-sided 95% Wilson lower bound of its validation safety reaches the target

# a multirun's rows: sequential (each its own graph, one after another) | shared (one graph over one store
# and executor at the sweep's end: artifacts the rows share computed once, their label tasks side by side)
until: null  # a stage name (or a list): run it and what it reads, nothing downstream (until=encode: labels, no training)
sweep_rows: sequential
progress: true  # log lines: per-stage counts done/total and an ETA, every 2 s on a terminal, 10 s into a log file

hydra:
  job:
    chdir: false
  callbacks:
    sweep_summary:  # a failing sweep row is recorded and the others still run; the end exits non-zero
      _target_: pipeline.sweep.SweepSummary
