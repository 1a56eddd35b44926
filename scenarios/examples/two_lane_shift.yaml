# TA-36 style lane shift: both lanes of a two-lane two-way road move 3.0 m left, onto the left shoulder
layout_id: two_lane_shift_3m
town_style: town01
family: lane_shift_return
seed: 7
road:
  speed_mph: 35
  lanes_per_direction: 1
  lane_width_m: 3.5
  shoulder_left_m: 3.2
  shoulder_right_m: 2.4
  two_way: true
  curve_radius_m: 0
work_zone:
  shift_offset_m: 3.0
  workspace_length_m: 80
  device_type: traffic_cone
