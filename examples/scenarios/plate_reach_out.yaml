# The plate of plate_three_arms.yaml carried 0.4 m away from arm3, an arm7
# whose shoulder drive is derated to 140 N·m (models/arm7_derated.sdf), with
# dynamic allocation from each arm's configuration-dependent limits.
# arm3's base is 0.75 m from the plate's center, so it starts folded
# (shoulder-to-tool 0.35 m) and ends stretched (0.75 m): its f_z capacity
# (errata item 4's rule, 140 N·m / lever) falls from about 400 N to 187 N
# while arm1 (arm7, elbow-bound near 450-480 N) and arm2 (arm7_light,
# wrist-bound at 136 N) keep theirs within a few per cent.
#   coopdrake carry --scenario examples/scenarios/plate_reach_out.yaml
#   coopdrake stability --carry examples/scenarios/plate_reach_out.yaml
arms:
- name: arm1
  model: package://coopdrake_models/arm7.sdf
  X_WA:
    translation: [0.0, -0.85, 0.0]
    rotation: !Rpy {deg: [0.0, 0.0, 90.0]}
  q_nominal: [0.0, 0.2, 0.0, -1.8, 0.0, 1.15, 0.0]
  grasp_frame: grasp1
- name: arm2
  model: package://coopdrake_models/arm7_light.sdf
  X_WA:
    translation: [0.736122, 0.425, 0.0]
    rotation: !Rpy {deg: [0.0, 0.0, -150.0]}
  q_nominal: [0.0, -0.33, 0.0, -2.3, 0.0, 1.95, 0.0]
  grasp_frame: grasp2
- name: arm3
  model: package://coopdrake_models/arm7_derated.sdf
  X_WA:
    translation: [-0.649519, 0.375, 0.0]
    rotation: !Rpy {deg: [0.0, 0.0, -30.0]}
  q_nominal: [0.0, 0.2, 0.0, -1.8, 0.0, 1.15, 0.0]
  grasp_frame: grasp3
object_model: package://coopdrake_models/plate.sdf
X_WO:
  translation: [0.0, 0.0, 0.4]
  rotation: {}
# The dynamic allocator on the zero-offset shares (empty beta: 1/3 each).
allocation: !DynamicNullSpace
  beta: []
  K: 1000.0
  epsilon: 0.05
  limits: !ConfigurationLimits {}
# 0.4 m along arm3's line of approach, (cos -30 deg, sin -30 deg, 0).
carry:
  displacement: [0.34641, -0.2, 0.0]
  start: 1.0
  duration: 4.0
duration: 6.0
