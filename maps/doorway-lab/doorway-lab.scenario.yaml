# doorway-lab: the paper's lab doorway.
# Written by tools/make_maps.py (edit the script, not this file). Format: maps/README.md.
# Units: metres and seconds in the map frame; headings in radians, arc angles in degrees.
description: 'The paper''s lab doorway for F1/10 cars: a thin wall with a 0.5 m gap; the cars start on an arc 1.8
  m from the gap, facing it, and park at x = 1.2 m behind it.'
zones:
- name: door
  polygon:
  - [-0.8, -0.8]
  - [0.8, -0.8]
  - [0.8, 0.8]
  - [-0.8, 0.8]
  kind: passage
gap:
  width: 0.5
  line:
  - [0.0, -0.25]
  - [0.0, 0.25]
kinds: [f110]
defaults: {kind: f110, robots: 3, time_limit: 75.0, success_radius: 0.5}
groups:
- name: through-the-gap
  start:
    arc:
      center: [0.0, 0.0]
      radius: 1.8
      from_deg: 140.0
      to_deg: 220.0
  goal:
    points:
    - [1.2, -0.85]
    - [1.2, 0.0]
    - [1.2, 0.85]
  heading: gap
