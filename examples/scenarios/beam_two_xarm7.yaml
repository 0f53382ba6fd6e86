# The Sec. V beam (3.405 kg, grasps at -+0.4 m from its center of mass) held
# from above by two UFactory xArm7 from PyPI's example-robot-data (install
# coopdrake[robots]), xarm7.urdf as it ships: its `world` link and
# `world_joint` are left out (X_WA places that world), its STL collision
# meshes too (a welded grasp needs none), and its joint damping (10/5/2
# N·m·s/rad) is compensated by the controllers. Its <transmission>s give an
# actuator per joint with the URDF's effort limits (50/50/30/30/30/20/20
# N·m). link_eef, fixed to link7 by joint_eef, is the tool: that weld is
# the wrist sensor, and link_eef turned by pi about x is T, upright over a
# top grasp. UFactory rates the xArm7 for 3.5 kg.
#   coopdrake hold-beam --scenario examples/scenarios/beam_two_xarm7.yaml
arms:
- name: arm1
  model: package://example-robot-data/robots/xarm_description/urdf/xarm7.urdf
  base_frame: link_base
  X_WA:
    translation: [0.0, -0.45, 0.0]
  tool_frame: link_eef
  X_FT:
    rotation: !Rpy {deg: [180.0, 0.0, 0.0]}
  wrench_sensor_joint: joint_eef
  payload_kg: 3.5
  q_nominal: [0.0, 0.3, 0.0, 0.8, 0.0, 0.5, 0.0]
  grasp_frame: grasp1
- name: arm2
  model: package://example-robot-data/robots/xarm_description/urdf/xarm7.urdf
  base_frame: link_base
  X_WA:
    translation: [0.0, 0.45, 0.0]
  tool_frame: link_eef
  X_FT:
    rotation: !Rpy {deg: [180.0, 0.0, 0.0]}
  wrench_sensor_joint: joint_eef
  payload_kg: 3.5
  q_nominal: [0.0, 0.3, 0.0, 0.8, 0.0, 0.5, 0.0]
  grasp_frame: grasp2
object_model: package://coopdrake_models/beam.sdf
X_WO:
  translation: [0.4, 0.0, 0.3]
