# Single-task perception: door only (see configs/multitask.yaml for the data recipe and
# docs/training.md). Train with  omnideep fit --config configs/door.yaml
seed_everything: 0
model:
  net:
    class_path: omnideep.models.perception.PerceptionNet
    init_args:
      # the default rig's omni camera (configs/data/*.yaml, rig: {}); must match the data's
      # manifest.json camera (checked at start)
      camera: {model: unified, width: 256, height: 256, cx: 127.5, cy: 127.5,
               fx: 81.76680849007353, fy: 81.76680849007353, xi: 0.85, k1: 0.0, k2: 0.0,
               r_min: 21.736024731558032, r_max: 126.0}
      backbone: small
      width: 16
      panorama_height: 64
      panorama_width: 256     # = door azimuth bins (data.door_bins follows it)
      tasks: [door]
      fuzzy: false      # preference heads exist for free space and semantic only
      dropout: 0.1
  lr: 0.002
  weight_decay: 0.0001
  loss_weights: null         # every loss weighs 1
  door_pos_weight: 3.0
  scheduler: onecycle
data:
  train_dir: data/train
  val_dir: data/val
  test_dir: data/test
  predict_dir: null
  label_source: groundtruth  # unused: place and door targets always come from the simulator
  eval_label_source: groundtruth
  batch_size: 8
  num_workers: 2
  augment: true
  max_frames: null
  frame_stride: 1
  eval_max_frames: null
  eval_frame_stride: 1
trainer:
  accelerator: cpu
  devices: 1
  max_epochs: 20
  precision: 32-true
  log_every_n_steps: 10
  default_root_dir: runs/door
  logger:
    - class_path: lightning.pytorch.loggers.CSVLogger
      init_args: {save_dir: runs, name: door}
    - class_path: lightning.pytorch.loggers.TensorBoardLogger
      init_args: {save_dir: runs/tensorboard, name: door}
  callbacks:
    - class_path: lightning.pytorch.callbacks.ModelCheckpoint
      init_args: {monitor: val/loss, mode: min, save_last: true, save_top_k: 1, filename: "best-{epoch:02d}"}
    - class_path: lightning.pytorch.callbacks.RichProgressBar
    - class_path: lightning.pytorch.callbacks.LearningRateMonitor
      init_args: {logging_interval: step}
    - class_path: omnideep.models.perception_module.PredictionWriter   # omnideep predict only
      init_args: {out_dir: runs/door/predictions}
