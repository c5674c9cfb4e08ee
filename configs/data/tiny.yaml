# For tests and quick looks: two tiny buildings (a corridor with two or three rooms), 12 frames
# in sequences of 6, three shards of 4 (shard 1 straddles both sequences). Seconds to generate.
name: tiny
seed: 0
frames: 12
num_buildings: 2
shard_size: 4
styles: [office, lab]
building:            # omnideep.sim.building.BuildingConfig.tiny()
  corridor_length: [7.0, 8.5]
  room_width: [3.2, 4.0]
  room_depth: [3.2, 4.0]
  second_side_prob: 0.0
  junction_prob: 0.0
  hall_prob: 0.0
  extra_door_prob: 0.5
  people_prob: 0.5
rig: {}              # the default rig: 256x256 omni camera (xi 0.85) at 1.1 m, PMD range camera
trajectory:
  num_frames: 6
