# omnideep bench perception: learned models vs the thesis's engineered baselines, same data,
# same machine (omnideep/benchmark/perception.py; docs/benchmark.md is rendered from its JSON).
# Paths are relative to the working directory (the repository root). Inputs that are missing
# (a split not generated, a checkpoint not trained, the real tour absent) are skipped with a note.
splits:                       # evaluation: unseen buildings (test) and held-out styles + camera (shift)
  test: data/test             # omnideep generate --config configs/data/test.yaml --out data/test
  shift: data/shift           # omnideep generate --config configs/data/shift.yaml --out data/shift
train:
  train: data/train           # omnideep generate --config configs/data/train.yaml --out data/train
zind: ../shared/realdata/zind-sample-tour   # real panoramas (evaluation only)
per_sequence: 8               # frames scored from the start of every sequence: 16 buildings x 8 frames
mc_samples: 4

learned:                      # the label-source study: same network, three label sources
  - name: cnn-omnidepth
    checkpoint: omnideep/assets/perception-small.ckpt     # the shipped model
    label_source: omnidepth
    description: small CNN, omni-depth labels, 1536 train frames (24 buildings), 6 epochs
  - name: cnn-rangecam
    checkpoint: runs/label-study/rangecam.ckpt           # trained with configs/bench/label_study.yaml
    label_source: rangecam
    description: small CNN, range-camera labels, 680 train frames, 5 epochs
  - name: cnn-groundtruth
    checkpoint: runs/label-study/groundtruth.ckpt
    label_source: groundtruth
    description: small CNN, renderer ground truth, 680 train frames, 5 epochs

baselines:                    # trained on the first frames of the first 24 train buildings
  - {task: freespace, method: stacked, per_sequence: 8, max_frames: 192,
     features: colour histograms + regions + lines + sonar, classifier: naive Bayes experts + stacking}
  - {task: freespace, method: fuzzy, per_sequence: 8, max_frames: 192,
     features: colour histograms + regions, classifier: fuzzy preference ensemble}
  - {task: freespace, method: stacked, name: freespace-stacked-rangecam, label_source: rangecam,
     per_sequence: 8, max_frames: 192, features: colour histograms + regions + lines + sonar,
     classifier: naive Bayes experts + stacking (range-camera labels)}
  - {task: freespace, method: online, per_sequence: 8, max_frames: 192,
     features: range-camera self-supervision, classifier: online selection of cues}
  - {task: semantic, method: superpixel_rf, per_sequence: 4, max_frames: 96,
     features: superpixel location/colour/intensity/shape/MR8, classifier: random forest}
  - {task: layout, method: cascade_rf, per_sequence: 4, max_frames: 96,
     features: oriented lines + floor-wall boundary + HOG, classifier: cascade random forest}
  - {task: door, method: hog_pyramid_rf, per_sequence: 8, max_frames: 192,
     features: HOG spatial pyramid, classifier: random forest + open/closed meta-classifier}
  - {task: place, method: kernel_combination, per_sequence: 8, max_frames: 192, settings: {augment: false},
     features: PHOW + dense SIFT + HOG + GIST, classifier: kernel-combination SVM}
  - {task: place, method: gist_rbf, per_sequence: 8, max_frames: 192, settings: {augment: false},
     features: GIST, classifier: RBF SVM}
  - {task: place, method: hog2x2_echi2, per_sequence: 8, max_frames: 192, settings: {augment: false},
     features: HOG 2x2 bag of words, classifier: exp-chi2 SVM}
  - {task: place, method: lbp_rbf, per_sequence: 8, max_frames: 192, settings: {augment: false},
     features: rotation-invariant LBP, classifier: RBF SVM}
  - {task: place, method: cnn_features_svm, name: place-cnn-linear, per_sequence: 8, max_frames: 192,
     settings: {checkpoint: omnideep/assets/perception-small.ckpt, classifier: linear},
     kind: learned-features, features: learned CNN (shipped model's encoder), classifier: linear SVM}
  - {task: place, method: cnn_features_svm, name: place-cnn-rf, per_sequence: 8, max_frames: 192,
     settings: {checkpoint: omnideep/assets/perception-small.ckpt, classifier: random_forest},
     kind: learned-features, features: learned CNN (shipped model's encoder), classifier: random forest}
