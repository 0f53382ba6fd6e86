# The Sec. V beam (3.405 kg, grasps at -+0.4 m from its center of mass) held
# from above by two Franka Pandas from PyPI's example-robot-data (install
# coopdrake[robots]): panda_collision.urdf, whose collision shapes are
# primitives. The description has no <transmission>, so the arms get an
# actuator per revolute joint with the URDF's effort limits (87 N·m on
# joints 1-4, 12 N·m on 5-7); its two finger joints are welded shut; its
# base floats until welded at X_WA. The tool frame T is panda_hand_tcp turned
# by pi about y (that frame's z points out of the hand: T upright over a top
# grasp); the wrist sensor is the hand's weld to the flange, and the hand,
# its fingers and the tool point below it are weight-compensated. Franka
# rates the Panda for 3 kg.
#   coopdrake hold-beam --scenario examples/scenarios/beam_two_pandas.yaml
arms:
- name: arm1
  model: package://example-robot-data/robots/panda_description/urdf/panda_collision.urdf
  base_frame: panda_link0
  X_WA:
    translation: [0.0, -0.4, 0.0]
  tool_frame: panda_hand_tcp
  X_FT:
    rotation: !Rpy {deg: [0.0, 180.0, 0.0]}
  wrench_sensor_joint: panda_hand_joint
  weld_joints: [panda_finger_joint1, panda_finger_joint2]
  add_actuators: true
  payload_kg: 3.0
  q_nominal: [0.0, -0.3, 0.0, -2.2, 0.0, 1.9, 0.785]
  grasp_frame: grasp1
- name: arm2
  model: package://example-robot-data/robots/panda_description/urdf/panda_collision.urdf
  base_frame: panda_link0
  X_WA:
    translation: [0.0, 0.4, 0.0]
  tool_frame: panda_hand_tcp
  X_FT:
    rotation: !Rpy {deg: [0.0, 180.0, 0.0]}
  wrench_sensor_joint: panda_hand_joint
  weld_joints: [panda_finger_joint1, panda_finger_joint2]
  add_actuators: true
  payload_kg: 3.0
  q_nominal: [0.0, -0.3, 0.0, -2.2, 0.0, 1.9, 0.785]
  grasp_frame: grasp2
object_model: package://coopdrake_models/beam.sdf
X_WO:
  translation: [0.45, 0.0, 0.4]
