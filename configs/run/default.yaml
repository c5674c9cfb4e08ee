# The main job's default (`omnideep run`, `make run`): an unseen building (seed 4242 is no
# dataset split's), the office style, the default rig, the default mission through a
# corridor, a doorway and a room, then global localisation on the map it built.
# Every field: omnideep/runtime/config.py (RunConfig).
seed: 4242
style: office
perception: onnx          # the shipped model, omnideep/assets/perception-small.onnx (MODEL_CARD.md)
mirror_average: true      # the model also sees the mirrored image (docs/runtime.md)
mission: >-
  follow the corridor and enter the first room on the left, then get out of the room,
  then follow the corridor until the end
rate_hz: 5.0
max_steps: 1200
particles: 1500
localisation_steps: 150
