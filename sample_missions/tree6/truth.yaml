format: pipetopo.truth/1
layout: layout.yaml
visits: [S, T1, B2, D2, B2, T1, B1, D1, B1, T1, S]
seed: 1
route_rule: right-most
mission_frame:
  origin_node: S
  origin_m: [0.0, 0.0]
  heading_deg: 1.066708
visit_truth:
- visit: '0000'
  node: S
  arrive_via: null
  leave_via: P1
  start_time_s: 1.0
  body_heading_deg: 0.0
  body_heading_unwrapped_deg: 0.0
  entry_heading_deg: null
  exits_deg: [358.933292]
  exit_pipes: [P1]
  exit_nodes: [T1]
  position_m: [0.00601, 0.022178]
  node_position_m: [0.0, 0.0]
  offset_m: [0.00601, 0.022178]
  pans_deg: [0.0, 29.639758, 59.887345, 90.078386, 120.020544, 150.348955, 180.160752, 210.423159, 240.699396,
    270.739202, 300.319429, 330.300958]
  distance_m: 0.0
- visit: '0001'
  node: T1
  arrive_via: P1
  leave_via: P4
  start_time_s: 23.075702
  body_heading_deg: 1.417784
  body_heading_unwrapped_deg: 1.417784
  entry_heading_deg: 178.933292
  exits_deg: [88.933292, 178.933292, 358.933292]
  exit_pipes: [P2, P1, P4]
  exit_nodes: [B1, S, B2]
  position_m: [3.015527, -0.05322]
  node_position_m: [2.99948, -0.055849]
  offset_m: [0.016047, 0.002629]
  pans_deg: [0.0, 30.082475, 59.816196, 90.268854, 121.00332, 151.281523, 181.278807, 211.170883, 241.212896,
    271.156098, 300.916497, 331.588251]
  distance_m: 3.010399
- visit: '0002'
  node: B2
  arrive_via: P4
  leave_via: P5
  start_time_s: 47.553016
  body_heading_deg: 359.297047
  body_heading_unwrapped_deg: -0.702953
  entry_heading_deg: 178.933292
  exits_deg: [178.933292, 313.933292]
  exit_pipes: [P4, P5]
  exit_nodes: [T1, D2]
  position_m: [6.49925, -0.123169]
  node_position_m: [6.498874, -0.121007]
  offset_m: [0.000376, -0.002162]
  pans_deg: [0.0, 30.203901, 60.873516, 90.216983, 120.294553, 150.864412, 181.159974, 211.059881, 241.025819,
    271.420754, 301.538423, 331.299395]
  distance_m: 3.484421
- visit: '0003'
  node: D2
  arrive_via: P5
  leave_via: P5
  start_time_s: 69.805068
  body_heading_deg: 314.370601
  body_heading_unwrapped_deg: -45.629399
  entry_heading_deg: 133.933292
  exits_deg: [133.933292]
  exit_pipes: [P5]
  exit_nodes: [B2]
  position_m: [8.488866, -2.162135]
  node_position_m: [8.461294, -2.157894]
  offset_m: [0.027572, -0.004242]
  pans_deg: [0.0, 30.303611, 60.453615, 91.001035, 120.860491, 150.543472, 180.214159, 210.260005, 240.225503,
    269.655862, 298.911162, 329.133522]
  distance_m: 2.848794
- visit: '0004'
  node: B2
  arrive_via: P5
  leave_via: P4
  start_time_s: 95.139706
  body_heading_deg: 135.069155
  body_heading_unwrapped_deg: 135.069155
  entry_heading_deg: 313.933292
  exits_deg: [178.933292, 313.933292]
  exit_pipes: [P4, P5]
  exit_nodes: [T1, D2]
  position_m: [6.492249, -0.102034]
  node_position_m: [6.498874, -0.121007]
  offset_m: [-0.006624, 0.018973]
  pans_deg: [0.0, 29.769995, 59.825567, 89.955554, 119.961779, 150.187267, 179.625442, 209.414794, 240.031364,
    269.185174, 299.334718, 329.162219]
  distance_m: 2.868871
- visit: '0005'
  node: T1
  arrive_via: P4
  leave_via: P2
  start_time_s: 120.575628
  body_heading_deg: 179.398741
  body_heading_unwrapped_deg: 179.398741
  entry_heading_deg: 358.933292
  exits_deg: [88.933292, 178.933292, 358.933292]
  exit_pipes: [P2, P1, P4]
  exit_nodes: [B1, S, B2]
  position_m: [3.000188, -0.060333]
  node_position_m: [2.99948, -0.055849]
  offset_m: [0.000708, -0.004483]
  pans_deg: [0.0, 30.443182, 60.56172, 91.327314, 121.407604, 151.749544, 182.036689, 211.870354, 241.700048,
    271.624623, 301.751802, 331.71827]
  distance_m: 3.492233
- visit: '0006'
  node: B1
  arrive_via: P2
  leave_via: P3
  start_time_s: 142.058139
  body_heading_deg: 87.238423
  body_heading_unwrapped_deg: 87.238423
  entry_heading_deg: 268.933292
  exits_deg: [268.933292, 358.933292]
  exit_pipes: [P2, P3]
  exit_nodes: [T1, D1]
  position_m: [3.043561, 2.433726]
  node_position_m: [3.046021, 2.443717]
  offset_m: [-0.00246, -0.009992]
  pans_deg: [0.0, 30.358737, 60.475784, 90.851359, 120.707979, 150.999731, 180.954871, 211.130467, 240.956487,
    270.965551, 300.858203, 331.1354]
  distance_m: 2.494434
- visit: '0007'
  node: D1
  arrive_via: P3
  leave_via: P3
  start_time_s: 163.615996
  body_heading_deg: 359.632936
  body_heading_unwrapped_deg: -0.367064
  entry_heading_deg: 178.933292
  exits_deg: [178.933292]
  exit_pipes: [P3]
  exit_nodes: [B1]
  position_m: [5.562767, 2.415705]
  node_position_m: [5.545588, 2.397176]
  offset_m: [0.017179, 0.018529]
  pans_deg: [0.0, 29.715221, 59.243311, 89.347026, 119.232677, 149.485899, 178.961042, 208.969321, 238.784687,
    268.360919, 298.27408, 328.918839]
  distance_m: 2.519104
- visit: 0008
  node: B1
  arrive_via: P3
  leave_via: P2
  start_time_s: 187.287277
  body_heading_deg: 180.176802
  body_heading_unwrapped_deg: 180.176802
  entry_heading_deg: 358.933292
  exits_deg: [268.933292, 358.933292]
  exit_pipes: [P2, P3]
  exit_nodes: [T1, D1]
  position_m: [3.025566, 2.448197]
  node_position_m: [3.046021, 2.443717]
  offset_m: [-0.020455, 0.00448]
  pans_deg: [0.0, 30.189825, 60.580375, 90.755464, 120.506072, 150.669893, 180.507356, 211.069119, 241.232634,
    271.792991, 301.605184, 331.787923]
  distance_m: 2.537366
- visit: 0009
  node: T1
  arrive_via: P2
  leave_via: P1
  start_time_s: 208.671911
  body_heading_deg: 267.890739
  body_heading_unwrapped_deg: 267.890739
  entry_heading_deg: 88.933292
  exits_deg: [88.933292, 178.933292, 358.933292]
  exit_pipes: [P2, P1, P4]
  exit_nodes: [B1, S, B2]
  position_m: [2.980771, -0.033853]
  node_position_m: [2.99948, -0.055849]
  offset_m: [-0.01871, 0.021997]
  pans_deg: [0.0, 29.915024, 59.920299, 89.846062, 119.923166, 150.246492, 180.408574, 211.227952, 240.475734,
    269.982211, 299.560677, 329.823497]
  distance_m: 2.482453
- visit: '0010'
  node: S
  arrive_via: P1
  leave_via: null
  start_time_s: 232.631579
  body_heading_deg: 179.516156
  body_heading_unwrapped_deg: 179.516156
  entry_heading_deg: 358.933292
  exits_deg: [358.933292]
  exit_pipes: [P1]
  exit_nodes: [T1]
  position_m: [-0.015237, 0.024124]
  node_position_m: [0.0, 0.0]
  offset_m: [-0.015237, 0.024124]
  pans_deg: [0.0, 29.756231, 59.994895, 90.653062, 120.907001, 150.843522, 180.762902, 210.578316, 240.353419,
    270.622929, 300.575516, 330.41485]
  distance_m: 2.996567
nodes:
  S: {material: clay, texture_seed: 1001635900, chamber: fitting, sediment: 0.032862, joint_spacing_m: 1.0,
    lookalike_of: null}
  T1: {material: concrete, texture_seed: 230812554, chamber: fitting, sediment: 0.042087, joint_spacing_m: 1.0,
    lookalike_of: null}
  B1: {material: brick, texture_seed: 1964188798, chamber: fitting, sediment: 0.025673, joint_spacing_m: 0.0,
    lookalike_of: null}
  D1: {material: clay, texture_seed: 339004026, chamber: fitting, sediment: 0.057958, joint_spacing_m: 2.0,
    lookalike_of: null}
  B2: {material: brick, texture_seed: 1580751916, chamber: fitting, sediment: 0.051107, joint_spacing_m: 1.0,
    lookalike_of: null}
  D2: {material: clay, texture_seed: 407324335, chamber: fitting, sediment: 0.032862, joint_spacing_m: 1.0,
    lookalike_of: S}
