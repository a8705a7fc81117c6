# Climb four members of the two-panel test tower (set-1 profiles).
schema: trusstouch-mission/1
mission: small-tower
description: Sim-in-the-loop test of the climbing skill.
world:
  tower: small_tower.yaml
  start: {member: leg0, at: 0.15, angle_deg: 180}
tree:
  sequence:
    name: Climb
    memory: true
    children:
      - {skill: climb_to_member, params: {member: h1.0, at: 0.2}}
      - {skill: climb_to_member, params: {member: d0.0a, at: 0.8}}
      - {skill: climb_to_member, params: {member: d1.0b, at: 0.35}}
      - {skill: climb_to_member, params: {member: h2.0, at: 0.65}}
