# Name only the members to inspect and let the robot find the way: each climb_route plans
# the quickest chain of holds on the tower's map from where the robot hangs, and climbs
# every member on it as climb_to_member does (recognised, held securely, checked against
# the map before the load moves). A failed step is retried at another hold, then avoided.
schema: trusstouch-mission/1
mission: route-inspection
description: Two members at the top of the tower section, the route planned by the robot.
world:
  tower: default
  start: {member: leg0, at: 0.12, angle_deg: 180}
tree:
  sequence:
    name: Inspect the top
    memory: true
    children:
      - {skill: climb_route, name: Climb to h3.0, params: {goal: h3.0},
         remap: {member: /inspection/member_1}}
      - {skill: climb_route, name: Climb to h3.3, params: {goal: h3.3, at: 0.5},
         remap: {member: /inspection/member_2}}
