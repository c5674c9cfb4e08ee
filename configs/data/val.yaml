# Validation split: unseen buildings (the split name salts every seed), seen styles.
name: val
seed: 0
frames: 1024
num_buildings: 8
shard_size: 128
styles: [office, lab, school]
building: {}
rig: {}
trajectory:
  num_frames: 128
