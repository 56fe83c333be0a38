# intersection: SocialGym intersection, 4 m corridors.
# Written by tools/make_maps.py (edit the script, not this file). Format: maps/README.md.
# Units: metres and seconds in the map frame; headings in radians, arc angles in degrees.
description: 'SocialGym intersection: a plus of 4 m wide corridors 16 m across; two flows, bottom → top and left
  → right, cross in the central 4 × 4 m square.'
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
groups:
- name: bottom-to-top
  start:
    rect: [-1.5, -7.5, 1.5, -4.0]
  goal:
    rect: [-1.5, 4.0, 1.5, 7.5]
  heading: zone
- name: left-to-right
  start:
    rect: [-7.5, -1.5, -4.0, 1.5]
  goal:
    rect: [4.0, -1.5, 7.5, 1.5]
  heading: zone
