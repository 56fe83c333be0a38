# doorway: SocialGym doorway (see shared/reference/graph_navigation.md §3.1).
# Written by tools/make_maps.py (edit the script, not this file). Format: maps/README.md.
# Units: metres and seconds in the map frame; headings in radians, arc angles in degrees.
description: 'SocialGym doorway: robots on the left pass a 1 m gap in a 1 m thick wall to goals spread over the
  right room.'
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
groups:
- name: left-to-right
  start:
    rect: [-7.5, -5.0, -2.5, 5.0]
  goal:
    rect: [2.5, -5.0, 7.5, 5.0]
  heading: zone
