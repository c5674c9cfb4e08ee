# The label-source study's training runs (configs/bench/perception.yaml, `learned:`): the
# multitask network trained on a CPU-sized subset of `train`, one run per label source:
#
#   omnideep fit --config configs/multitask.yaml --config configs/bench/label_study.yaml \
#       --data.label_source rangecam        # then: --data.label_source groundtruth
#   cp runs/label-study/version_N/checkpoints/best-*.ckpt runs/label-study/<rangecam|groundtruth>.ckpt
#
# (omni-depth labels: the shipped model, omnideep/assets/MODEL_CARD.md). Range-camera labels
# need `omnideep labels --data data/train --source rangecam --first-shards 24` first.
data:
  train_dir: data/train
  val_dir: data/val
  test_dir: data/test
  eval_label_source: groundtruth
  batch_size: 8
  num_workers: 0
  max_frames: 680
  frame_stride: 3
  eval_max_frames: 256
  eval_frame_stride: 4
trainer:
  max_epochs: 5
  log_every_n_steps: 10
  default_root_dir: runs/label-study
  logger:
    - class_path: lightning.pytorch.loggers.CSVLogger
      init_args: {save_dir: runs, name: label-study}
  callbacks:
    - class_path: lightning.pytorch.callbacks.ModelCheckpoint
      init_args: {monitor: val/loss, mode: min, save_last: true, save_top_k: 1, filename: "best-{epoch:02d}"}
  enable_progress_bar: false
