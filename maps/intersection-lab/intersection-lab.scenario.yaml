# intersection-lab: the paper's lab intersection.
# Written by tools/make_maps.py (edit the script, not this file). Format: maps/README.md.
# Units: metres and seconds in the map frame; headings in radians, arc angles in degrees.
description: 'The paper''s lab intersection: four 1.6 m wide arms 3 m long around a 1.6 m square; one robot per
  arm 2.5 m from the centre facing it (in the right-hand lane), each bound for the end of a random other arm (parked
  in the other lane, so an arriving robot can pass a waiting one).'
zones:
- name: junction
  polygon:
  - [-1.0, -1.0]
  - [1.0, -1.0]
  - [1.0, 1.0]
  - [-1.0, 1.0]
  kind: junction
narrowest_passage: 1.6
kinds: [f110, jackal]
defaults: {kind: f110, robots: 4, time_limit: 75.0, success_radius: 0.5}
groups:
- name: bottom
  start:
    points:
    - [0.35, -2.5, 1.570796]
  goal:
    points:
    - [-0.35, -3.35]
  goal_choice: other-group
- name: right
  start:
    points:
    - [2.5, 0.35, 3.141593]
  goal:
    points:
    - [3.35, -0.35]
  goal_choice: other-group
- name: top
  start:
    points:
    - [-0.35, 2.5, -1.570796]
  goal:
    points:
    - [0.35, 3.35]
  goal_choice: other-group
- name: left
  start:
    points:
    - [-2.5, -0.35, 0.0]
  goal:
    points:
    - [-3.35, 0.35]
  goal_choice: other-group
