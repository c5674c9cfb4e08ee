# Test split: unseen buildings, seen styles, the training rig.
name: test
seed: 0
frames: 2048
num_buildings: 16
shard_size: 128
styles: [office, lab, school]
building: {}
rig: {}
trajectory:
  num_frames: 128
