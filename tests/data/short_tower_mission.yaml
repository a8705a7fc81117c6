# Climb two members of the two-panel test tower (set-1 profiles): a whole mission, short,
# for the tests of what runs missions (links, nodes, the demo) rather than of climbing.
schema: trusstouch-mission/1
mission: short-climb
description: Sim-in-the-loop test of what runs a climbing mission.
world:
  tower: small_tower.yaml
  start: {member: leg0, at: 0.15, angle_deg: 180}
tree:
  sequence:
    name: Climb
    memory: true
    children:
      - {skill: climb_to_member, params: {member: h1.0, at: 0.2}}
      - {skill: climb_to_member, params: {member: d0.0a, at: 0.3}}
