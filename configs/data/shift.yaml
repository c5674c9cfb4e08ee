# Shifted test split (our "Dataset II"): unseen buildings in the held-out styles (no texture
# family or palette colour shared with training), a different mirror (xi 0.95 instead of
# 0.85), a 320x320 image instead of 256x256 and the camera at 0.95 m instead of 1.1 m.
name: shift
seed: 0
frames: 2048
num_buildings: 16
shard_size: 128
styles: [hospital, warehouse]
building: {}
rig:
  camera_height: 0.95
  omni_camera:       # omnideep.sim.omnicam.default_omni_camera(320, xi=0.95)
    model: unified
    xi: 0.95
    fx: 118.71659840102332
    fy: 118.71659840102332
    cx: 159.5
    cy: 159.5
    width: 320
    height: 320
    r_min: 29.84044714903145
    r_max: 158.0
    k1: 0.0
    k2: 0.0
trajectory:
  num_frames: 128
