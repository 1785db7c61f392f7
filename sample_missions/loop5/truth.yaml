format: pipetopo.truth/1
layout: layout.yaml
visits: [A, T, C1, C2, C3, T, C3, C2, C1, T, A]
seed: 2
route_rule: right-most
mission_frame:
  origin_node: A
  origin_m: [0.0, 0.0]
  heading_deg: 0.39574
visit_truth:
- visit: '0000'
  node: A
  arrive_via: null
  leave_via: P1
  start_time_s: 1.0
  body_heading_deg: 0.0
  body_heading_unwrapped_deg: 0.0
  entry_heading_deg: null
  exits_deg: [359.60426]
  exit_pipes: [P1]
  exit_nodes: [T]
  position_m: [0.009789, 0.013346]
  node_position_m: [0.0, 0.0]
  offset_m: [0.009789, 0.013346]
  pans_deg: [0.0, 45.228376, 90.651395, 135.66459, 181.432464, 225.958293, 271.735048, 316.848285]
  distance_m: 0.0
- visit: '0001'
  node: T
  arrive_via: P1
  leave_via: P2
  start_time_s: 21.088844
  body_heading_deg: 355.60503
  body_heading_unwrapped_deg: -4.39497
  entry_heading_deg: 179.60426
  exits_deg: [89.60426, 179.60426, 359.60426]
  exit_pipes: [P5, P1, P2]
  exit_nodes: [C3, A, C1]
  position_m: [3.025623, -0.022599]
  node_position_m: [2.999928, -0.020721]
  offset_m: [0.025694, -0.001879]
  pans_deg: [0.0, 46.093324, 90.957794, 135.177755, 179.42603, 223.999901, 268.616234, 313.943206]
  distance_m: 3.01601
- visit: '0002'
  node: C1
  arrive_via: P2
  leave_via: P3
  start_time_s: 41.025014
  body_heading_deg: 1.521311
  body_heading_unwrapped_deg: 1.521311
  entry_heading_deg: 179.60426
  exits_deg: [89.60426, 179.60426]
  exit_pipes: [P3, P2]
  exit_nodes: [C2, T]
  position_m: [5.994851, -0.066324]
  node_position_m: [5.999857, -0.041442]
  offset_m: [-0.005006, -0.024882]
  pans_deg: [0.0, 44.53734, 90.324175, 136.075749, 181.304187, 226.479401, 271.641556, 316.255704]
  distance_m: 2.96946
- visit: '0003'
  node: C2
  arrive_via: P3
  leave_via: P4
  start_time_s: 62.959748
  body_heading_deg: 93.397239
  body_heading_unwrapped_deg: 93.397239
  entry_heading_deg: 269.60426
  exits_deg: [179.60426, 269.60426]
  exit_pipes: [P4, P3]
  exit_nodes: [C3, C1]
  position_m: [6.015658, 2.929071]
  node_position_m: [6.020578, 2.958487]
  offset_m: [-0.004919, -0.029416]
  pans_deg: [0.0, 45.370898, 90.645424, 135.546031, 180.368027, 225.364043, 271.325987, 316.670967]
  distance_m: 2.995467
- visit: '0004'
  node: C3
  arrive_via: P4
  leave_via: P5
  start_time_s: 84.800103
  body_heading_deg: 180.825456
  body_heading_unwrapped_deg: 180.825456
  entry_heading_deg: 359.60426
  exits_deg: [269.60426, 359.60426]
  exit_pipes: [P5, P4]
  exit_nodes: [T, C2]
  position_m: [3.031132, 2.997596]
  node_position_m: [3.020649, 2.979208]
  offset_m: [0.010483, 0.018389]
  pans_deg: [0.0, 43.983848, 89.374827, 133.407538, 178.874272, 223.742183, 268.349472, 312.518869]
  distance_m: 2.984929
- visit: '0005'
  node: T
  arrive_via: P5
  leave_via: P5
  start_time_s: 106.809283
  body_heading_deg: 271.673152
  body_heading_unwrapped_deg: 271.673152
  entry_heading_deg: 89.60426
  exits_deg: [89.60426, 179.60426, 359.60426]
  exit_pipes: [P5, P1, P2]
  exit_nodes: [C3, A, C1]
  position_m: [3.024421, -0.009693]
  node_position_m: [2.999928, -0.020721]
  offset_m: [0.024493, 0.011028]
  pans_deg: [0.0, 46.25781, 90.90076, 135.596359, 180.719552, 224.852013, 269.642444, 315.277023]
  distance_m: 3.007264
- visit: '0006'
  node: C3
  arrive_via: P5
  leave_via: P4
  start_time_s: 130.827502
  body_heading_deg: 90.158487
  body_heading_unwrapped_deg: 450.158487
  entry_heading_deg: 269.60426
  exits_deg: [269.60426, 359.60426]
  exit_pipes: [P5, P4]
  exit_nodes: [T, C2]
  position_m: [3.024721, 3.003216]
  node_position_m: [3.020649, 2.979208]
  offset_m: [0.004072, 0.024008]
  pans_deg: [0.0, 45.137058, 90.643854, 135.065122, 179.778603, 223.664431, 269.778487, 315.383201]
  distance_m: 3.012839
- visit: '0007'
  node: C2
  arrive_via: P4
  leave_via: P3
  start_time_s: 152.706224
  body_heading_deg: 357.591501
  body_heading_unwrapped_deg: 357.591501
  entry_heading_deg: 179.60426
  exits_deg: [179.60426, 269.60426]
  exit_pipes: [P4, P3]
  exit_nodes: [C3, C1]
  position_m: [5.997684, 2.946838]
  node_position_m: [6.020578, 2.958487]
  offset_m: [-0.022894, -0.011649]
  pans_deg: [0.0, 44.11615, 89.149409, 133.77287, 178.6503, 223.159332, 268.196754, 313.717719]
  distance_m: 2.973281
- visit: 0008
  node: C1
  arrive_via: P3
  leave_via: P2
  start_time_s: 174.533698
  body_heading_deg: 272.847882
  body_heading_unwrapped_deg: 272.847882
  entry_heading_deg: 89.60426
  exits_deg: [89.60426, 179.60426]
  exit_pipes: [P3, P2]
  exit_nodes: [C2, T]
  position_m: [6.003699, -0.027715]
  node_position_m: [5.999857, -0.041442]
  offset_m: [0.003842, 0.013726]
  pans_deg: [0.0, 44.51689, 89.053998, 135.157051, 180.018801, 226.061884, 271.470314, 316.264855]
  distance_m: 2.97444
- visit: 0009
  node: T
  arrive_via: P2
  leave_via: P1
  start_time_s: 196.648338
  body_heading_deg: 180.22319
  body_heading_unwrapped_deg: 180.22319
  entry_heading_deg: 359.60426
  exits_deg: [89.60426, 179.60426, 359.60426]
  exit_pipes: [P5, P1, P2]
  exit_nodes: [C3, A, C1]
  position_m: [2.995187, -0.017416]
  node_position_m: [2.999928, -0.020721]
  offset_m: [-0.004742, 0.003305]
  pans_deg: [0.0, 44.985637, 89.406204, 134.155618, 178.859736, 223.505812, 269.089439, 314.505255]
  distance_m: 3.008512
- visit: '0010'
  node: A
  arrive_via: P1
  leave_via: null
  start_time_s: 216.717253
  body_heading_deg: 181.312785
  body_heading_unwrapped_deg: 181.312785
  entry_heading_deg: 359.60426
  exits_deg: [359.60426]
  exit_pipes: [P1]
  exit_nodes: [T]
  position_m: [-0.015968, -0.02481]
  node_position_m: [0.0, 0.0]
  offset_m: [-0.015968, -0.02481]
  pans_deg: [0.0, 45.820556, 91.117199, 136.373246, 181.457578, 226.171615, 271.374054, 316.352108]
  distance_m: 3.011032
nodes:
  A: {material: clay, texture_seed: 1426993141, chamber: fitting, sediment: 0.059726, joint_spacing_m: 2.0,
    lookalike_of: null}
  T: {material: brick, texture_seed: 1934733814, chamber: fitting, sediment: 0.056501, joint_spacing_m: 0.0,
    lookalike_of: null}
  C1: {material: clay, texture_seed: 580560073, chamber: fitting, sediment: 0.048551, joint_spacing_m: 1.0,
    lookalike_of: null}
  C2: {material: brick, texture_seed: 1582321733, chamber: fitting, sediment: 0.025397, joint_spacing_m: 1.0,
    lookalike_of: null}
  C3: {material: brick, texture_seed: 540852912, chamber: fitting, sediment: 0.079186, joint_spacing_m: 2.0,
    lookalike_of: null}
