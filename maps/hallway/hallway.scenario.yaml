# hallway: two rooms and a 1 m corridor.
# Written by tools/make_maps.py (edit the script, not this file). Format: maps/README.md.
# Units: metres and seconds in the map frame; headings in radians, arc angles in degrees.
description: Two 3 × 3 m rooms joined by a 10 m corridor 1.0 m wide (one Jackal at a time); two opposing streams;
  the whole corridor is the conflict zone. Goals lie in the back of the rooms, clear of the corridor mouth.
zones:
- name: corridor
  polygon:
  - [-5.0, -0.5]
  - [5.0, -0.5]
  - [5.0, 0.5]
  - [-5.0, 0.5]
  kind: passage
gap:
  width: 1.0
  line:
  - [0.0, -0.5]
  - [0.0, 0.5]
narrowest_passage: 1.0
kinds: [jackal, f110, spot]
defaults: {kind: jackal, robots: 4, time_limit: 75.0, success_radius: 0.5}
goals_clear_of_starts: true
groups:
- name: left-to-right
  start:
    rect: [-8.0, -1.5, -5.0, 1.5]
  goal:
    rect: [6.2, -1.5, 8.0, 1.5]
  heading: zone
- name: right-to-left
  start:
    rect: [5.0, -1.5, 8.0, 1.5]
  goal:
    rect: [-8.0, -1.5, -6.2, 1.5]
  heading: zone
