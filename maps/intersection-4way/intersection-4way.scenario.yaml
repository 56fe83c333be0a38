# intersection-4way: SocialGym intersection, robots on all four arms.
# Written by tools/make_maps.py (edit the script, not this file). Format: maps/README.md.
# Units: metres and seconds in the map frame; headings in radians, arc angles in degrees.
description: The SocialGym intersection with robots on every arm, each bound for the end of a random other arm.
zones:
- name: junction
  polygon:
  - [-2.0, -2.0]
  - [2.0, -2.0]
  - [2.0, 2.0]
  - [-2.0, 2.0]
  kind: junction
narrowest_passage: 4.0
kinds: [jackal, spot, f110]
defaults: {kind: jackal, robots: 4, time_limit: 75.0, success_radius: 0.5}
goals_clear_of_starts: true
groups:
- name: bottom
  start:
    rect: &id001 [-1.5, -7.5, 1.5, -4.0]
  goal:
    rect: *id001
  goal_choice: other-group
  heading: zone
- name: left
  start:
    rect: &id002 [-7.5, -1.5, -4.0, 1.5]
  goal:
    rect: *id002
  goal_choice: other-group
  heading: zone
- name: top
  start:
    rect: &id003 [-1.5, 4.0, 1.5, 7.5]
  goal:
    rect: *id003
  goal_choice: other-group
  heading: zone
- name: right
  start:
    rect: &id004 [4.0, -1.5, 7.5, 1.5]
  goal:
    rect: *id004
  goal_choice: other-group
  heading: zone
