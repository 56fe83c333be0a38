# doorway-swap: SocialGym doorway (see shared/reference/graph_navigation.md §3.1), two-way.
# Written by tools/make_maps.py (edit the script, not this file). Format: maps/README.md.
# Units: metres and seconds in the map frame; headings in radians, arc angles in degrees.
description: The doorway room with robots on both sides, each bound for the other side (robots alternate between
  the two groups).
zones:
- name: door
  polygon:
  - [-2.0, -1.0]
  - [2.0, -1.0]
  - [2.0, 1.0]
  - [-2.0, 1.0]
  kind: passage
gap:
  width: 1.0
  line:
  - [0.0, -0.5]
  - [0.0, 0.5]
kinds: [jackal, spot, f110]
defaults: {kind: jackal, robots: 4, time_limit: 75.0, success_radius: 0.5}
goals_clear_of_starts: true
groups:
- name: left-to-right
  start:
    rect: &id002 [-7.5, -5.0, -2.5, 5.0]
  goal:
    rect: &id001 [2.5, -5.0, 7.5, 5.0]
  heading: zone
- name: right-to-left
  start:
    rect: *id001
  goal:
    rect: *id002
  heading: zone
