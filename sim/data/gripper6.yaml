# Gripper description: the soft two-finger gripper #6 of the thesis, as simulated.
# Lengths in millimetres, angles in degrees, stiffness in N*m/rad, forces in newtons.
# Frame: palm face at y = 0, fingers reaching towards -y, the member axis along z.
# The topology designer writes files of this form for new designs.
schema: trusstouch-gripper/1
id: gripper6
title: soft two-finger gripper no. 6 (TPU fingers, one linear actuator, 12 FSR 400 pads)
palm:
  width: 74          # x extent of the palm face
  thickness: 12
  depth: 36          # z extent (along the member)
fingers:
  hinge_x: 40        # |x| of each finger's base hinge on the palm face
  links: 5           # compliant chain: link 0 is driven, joints 1..4 are springs
  link_length: 20
  thickness: 7
  width: 30          # z extent
  link_mass_kg: 0.012
  # Passive flexure joints: fingers printed in Shore 85A TPU (E ~ 26 MPa), flexures 2.0 mm
  # thick and 30 mm wide, k = E*I/l = 26e6 * (30e-3 * 2e-3^3 / 12) / 6e-3 ~ 0.087 N*m/rad;
  # with the stiffening ribs of gripper #6 they press with up to ~0.2 N*m.
  flexure_torque: 0.2
  rest_curl: 4        # rest angle of each passive joint at zero stroke, curling inwards
actuator:
  # Linear actuator with 85 mm stroke (as the thesis's gripper) driving the compliant
  # mechanism: over the stroke each finger base turns from open_angle to closed_angle and
  # each passive joint's unloaded angle curls by curl_per_joint (the topology-optimised
  # finger bends as it closes). A link that meets the member stops; the flexures deflect.
  stroke: 85
  open_angle: -30      # finger base angle at zero stroke (negative: splayed outwards)
  closed_angle: 60
  curl_per_joint: 24
  speed: 170           # mm/s of stroke while closing (sim speed-up; the real one is 20 mm/s)
  stall_torque: 1.2    # N*m at each finger base when the actuator stalls (~ 60 N push)
pads:
  # Interlink FSR 400: 5.08 mm active circle under a 16 x 16 mm TPU button 1.5 mm proud.
  size: 16
  proud: 1.5
  palm_x: [-18, 18]        # palm pads at these x
  finger_links: [0, 1, 2, 3, 4]   # one pad on the inner face of each of these links
contact:
  # Soft contact between the pads' silicone skin and steel: stiffness and damping of each
  # contact point (Bullet keeps up to 4 per pad, so a flat pad is ~4x stiffer): a 1.5 mm
  # Shore 20A skin (E ~ 0.5 MPa) over 12 x 12 mm gives E*A/t ~ 48 kN/m. Coulomb friction
  # of silicone on galvanised steel.
  stiffness: 10000
  damping: 30
  friction: 0.6
holding:
  # The load test (sim/holding.py): the robot's load ramps up on the grasp while the palm
  # may slide along and turn about the member. The pads' silicone skin and the TPU fingers
  # give elastically before they slide: in the simulator a holding grasp moves under 1 mm
  # along the member and turns up to ~7 deg (the fingers' flexures twist), while one that
  # lets go runs past 10 mm and 20 deg within a few steps of the ramp. The limits sit
  # between: beyond 3 mm or 8 deg the grasp has slid. A palm that turns more than 10 deg
  # when the wrist lets go, unloaded, had its fingers on the section's toes, not round it.
  max_slip_mm: 3.0
  max_rotation_deg: 8.0
  max_settle_deg: 10.0
