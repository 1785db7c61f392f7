format: pipetopo.layout/1
name: tree6
nodes:
- id: S
  x: 0.0
  y: 0.0
  kind: entry
- id: T1
  x: 3.0
  y: 0.0
  kind: junction
- id: B1
  x: 3.0
  y: 2.5
  kind: bend
- id: D1
  x: 5.5
  y: 2.5
  kind: dead_end
- id: B2
  x: 6.5
  y: 0.0
  kind: bend
- id: D2
  x: 8.5
  y: -2.0
  kind: dead_end
pipes:
- id: P1
  from: S
  to: T1
  diameter_m: 0.2
  length_m: 3.0
  heading_from_deg: 0.0
  heading_to_deg: 180.0
- id: P2
  from: T1
  to: B1
  diameter_m: 0.2
  length_m: 2.5
  heading_from_deg: 90.0
  heading_to_deg: 270.0
- id: P3
  from: B1
  to: D1
  diameter_m: 0.2
  length_m: 2.5
  heading_from_deg: 0.0
  heading_to_deg: 180.0
- id: P4
  from: T1
  to: B2
  diameter_m: 0.2
  length_m: 3.5
  heading_from_deg: 0.0
  heading_to_deg: 180.0
- id: P5
  from: B2
  to: D2
  diameter_m: 0.2
  length_m: 2.8284271247461903
  heading_from_deg: 315.0
  heading_to_deg: 135.0
