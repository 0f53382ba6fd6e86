# Three arms hold a 4 kg plate (models/plate.sdf) from three sides: two
# 7-DoF arms of the arm7 model (LBR iiwa 14 figures) and one arm7_light
# (Panda figures). Each base is 0.85 m from the plate's center, its x axis
# toward it, 0.4 m below the plate: every arm sees the geometry of the
# Sec. V beam. The weighted inverse with empty beta: the zero-offset shares
# (1/3 each).
#   coopdrake hold --scenario examples/scenarios/plate_three_arms.yaml
#   coopdrake carry --scenario examples/scenarios/plate_three_arms.yaml
arms:
- name: arm1
  model: package://coopdrake_models/arm7.sdf
  X_WA:
    translation: [-0.000000, -0.850000, 0.0]
    rotation: !Rpy {deg: [0.0, 0.0, 90.0]}
  q_nominal: [0.0, 0.2, 0.0, -1.8, 0.0, 1.15, 0.0]
  grasp_frame: grasp1
- name: arm2
  model: package://coopdrake_models/arm7.sdf
  X_WA:
    translation: [0.736122, 0.425000, 0.0]
    rotation: !Rpy {deg: [0.0, 0.0, -150.0]}
  q_nominal: [0.0, 0.2, 0.0, -1.8, 0.0, 1.15, 0.0]
  grasp_frame: grasp2
- name: arm3
  model: package://coopdrake_models/arm7_light.sdf
  X_WA:
    translation: [-0.736122, 0.425000, 0.0]
    rotation: !Rpy {deg: [0.0, 0.0, -30.0]}
  q_nominal: [0.0, -0.33, 0.0, -2.3, 0.0, 1.95, 0.0]
  grasp_frame: grasp3
object_model: package://coopdrake_models/plate.sdf
X_WO:
  translation: [0.0, 0.0, 0.4]
  rotation: {}
allocation: !WeightedInverse {beta: []}
