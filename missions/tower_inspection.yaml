# Climb a route of eight members of mixed profiles up a tower section, recognising each by
# touch before the load is transferred to it. The robot starts held low on leg 0; every
# step moves the free gripper, recognises the member, holds it securely, checks it is the
# profile the map gives, then opens the other gripper (refused unless this one is secure).
schema: trusstouch-mission/1
mission: tower-inspection
description: Eight members of a lattice-tower section climbed and recognised (set 3 model).
world:
  tower: default          # sim/data/tower_section.yaml; or a tower description file
  start: {member: leg0, at: 0.12, angle_deg: 180}
tree:
  sequence:
    name: Climb the route
    memory: true
    children:
      - {skill: climb_to_member, name: Climb to h1.0, params: {member: h1.0, at: 0.2},
         remap: {member: /inspection/member_1, aoa_deg: /inspection/aoa_1}}
      - {skill: climb_to_member, name: Climb to d1.0b, params: {member: d1.0b, at: 0.65},
         remap: {member: /inspection/member_2, aoa_deg: /inspection/aoa_2}}
      - {skill: climb_to_member, name: Climb to d2.0a, params: {member: d2.0a, at: 0.2},
         remap: {member: /inspection/member_3, aoa_deg: /inspection/aoa_3}}
      - {skill: climb_to_member, name: Climb to h3.0, params: {member: h3.0, at: 0.2},
         remap: {member: /inspection/member_4, aoa_deg: /inspection/aoa_4}}
      - {skill: climb_to_member, name: Climb to d2.3a, params: {member: d2.3a, at: 0.8},
         remap: {member: /inspection/member_5, aoa_deg: /inspection/aoa_5}}
      - {skill: climb_to_member, name: Climb to h3.3, params: {member: h3.3, at: 0.35},
         remap: {member: /inspection/member_6, aoa_deg: /inspection/aoa_6}}
      - {skill: climb_to_member, name: Climb to d2.0b, params: {member: d2.0b, at: 0.8},
         remap: {member: /inspection/member_7, aoa_deg: /inspection/aoa_7}}
      - {skill: climb_to_member, name: Climb to h2.3, params: {member: h2.3, at: 0.5},
         remap: {member: /inspection/member_8, aoa_deg: /inspection/aoa_8}}
