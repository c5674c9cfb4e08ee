# The default mission with faults injected (docs/runtime.md, "Faults"): two lost camera
# frames, an odometry spike, a person stepping in front of the robot in the corridor, and
# the first room's door swinging shut as the robot comes back past it. The loop keeps
# running, reports each fault in metrics.json (`faults`) and stops rather than drive into
# anything. `omnideep run --config configs/run/faults.yaml --out out/run-faults`
seed: 4242
style: office
perception: onnx
mission: >-
  follow the corridor and enter the first room on the left, then get out of the room,
  then follow the corridor until the end
rate_hz: 5.0
max_steps: 1200
particles: 1500
localisation_steps: 150
faults:
  drop_frames: [10, 11]
  odometry_spike: 20
  person_at_frame: 40
  person_distance: 1.0
  person_frames: 20
  close_door_at_frame: 120
