# Training split (our "Dataset I"): 64 buildings in the training styles, COLD-like tours of
# 128 frames (25.6 s at 5 Hz) with in-place rotations; whole sequences per shard.
name: train
seed: 0
frames: 8192
num_buildings: 64
shard_size: 128
styles: [office, lab, school]
building: {}         # full buildings: corridors with a junction, rooms on both sides, a hall
rig: {}              # 256x256 omni camera (xi 0.85) at 1.1 m, PMD range camera
trajectory:
  num_frames: 128
