format: pipetopo.layout/1
name: loop5
nodes:
- id: A
  x: 0.0
  y: 0.0
  kind: entry
- id: T
  x: 3.0
  y: 0.0
  kind: junction
- id: C1
  x: 6.0
  y: 0.0
  kind: bend
- id: C2
  x: 6.0
  y: 3.0
  kind: bend
- id: C3
  x: 3.0
  y: 3.0
  kind: bend
pipes:
- id: P1
  from: A
  to: T
  diameter_m: 0.2
  length_m: 3.0
  heading_from_deg: 0.0
  heading_to_deg: 180.0
- id: P2
  from: T
  to: C1
  diameter_m: 0.2
  length_m: 3.0
  heading_from_deg: 0.0
  heading_to_deg: 180.0
- id: P3
  from: C1
  to: C2
  diameter_m: 0.2
  length_m: 3.0
  heading_from_deg: 90.0
  heading_to_deg: 270.0
- id: P4
  from: C2
  to: C3
  diameter_m: 0.2
  length_m: 3.0
  heading_from_deg: 180.0
  heading_to_deg: 0.0
- id: P5
  from: C3
  to: T
  diameter_m: 0.2
  length_m: 3.0
  heading_from_deg: 270.0
  heading_to_deg: 90.0
