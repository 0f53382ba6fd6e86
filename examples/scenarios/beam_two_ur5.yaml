# The Sec. V beam held from above by two 6-DoF Universal Robots UR5 from
# PyPI's example-robot-data (install coopdrake[robots]), ur5_robot.urdf as
# it ships: its `world` link and `world_joint` are left out (X_WA places
# that world), its STL collision meshes too (a welded grasp needs none).
# Its <transmission>s give an actuator per joint with the URDF's effort
# limits (150 N·m on joints 1-3, 28 N·m on 4-6). tool0 is the flange's tool
# frame: its fixed joint to wrist_3_link is the wrist sensor, and tool0
# turned by pi about x is T, upright over a top grasp. With six joints the
# controllers have no null space, hence no posture term. Universal Robots
# rates the UR5 for 5 kg.
#   coopdrake hold-beam --scenario examples/scenarios/beam_two_ur5.yaml
arms:
- name: arm1
  model: package://example-robot-data/robots/ur_description/urdf/ur5_robot.urdf
  base_frame: base_link
  X_WA:
    translation: [0.0, -0.45, 0.0]
  tool_frame: tool0
  X_FT:
    rotation: !Rpy {deg: [180.0, 0.0, 0.0]}
  wrench_sensor_joint: wrist_3_link-tool0_fixed_joint
  payload_kg: 5.0
  q_nominal: [0.0, -1.8, 1.8, -1.57, -1.57, 0.0]
  grasp_frame: grasp1
- name: arm2
  model: package://example-robot-data/robots/ur_description/urdf/ur5_robot.urdf
  base_frame: base_link
  X_WA:
    translation: [0.0, 0.45, 0.0]
  tool_frame: tool0
  X_FT:
    rotation: !Rpy {deg: [180.0, 0.0, 0.0]}
  wrench_sensor_joint: wrist_3_link-tool0_fixed_joint
  payload_kg: 5.0
  q_nominal: [0.0, -1.8, 1.8, -1.57, -1.57, 0.0]
  grasp_frame: grasp2
object_model: package://coopdrake_models/beam.sdf
X_WO:
  translation: [0.45, 0.0, 0.3]
