# The reach-out carry of plate_reach_out.yaml made to bind its falling limit,
# in 2 s, for the carry-speed part of the stability study (docs/stability.md):
#   coopdrake stability --carry examples/scenarios/plate_reach_out_heavy.yaml
# arm3's f_z capacity falls as it reaches out (its derated shoulder; errata
# item 4's rule, the effort its own weight leaves). To make that limit bind,
# the plate weighs 75 kg (arm3's static share, about 245 N, ends above its
# final capacity); arm2 is an arm7 (arm7_light's wrist cannot take the shed
# load); and K is 20 N/s, so that the allocation lags at carry durations an
# arm can drive (at the reach-out's K = 1000 N/s the shortest carry is a few
# hundredths of a second). Near the boundary arm3's torques may still clip
# (the capacity takes each wrench component alone): the study measures the
# allocated wrenches, which the clipping does not change.
arms:
- name: arm1
  model: package://coopdrake_models/arm7.sdf
  X_WA:
    translation: [0.0, -0.85, 0.0]
    rotation: !Rpy {deg: [0.0, 0.0, 90.0]}
  q_nominal: [0.0, 0.2, 0.0, -1.8, 0.0, 1.15, 0.0]
  grasp_frame: grasp1
- name: arm2
  model: package://coopdrake_models/arm7.sdf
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
object_mass: 75.0
# The dynamic allocator on the zero-offset shares (empty beta: 1/3 each).
allocation: !DynamicNullSpace
  beta: []
  K: 20.0
  epsilon: 0.05
  limits: !ConfigurationLimits {}
# 0.4 m along arm3's line of approach, (cos -30 deg, sin -30 deg, 0).
carry:
  displacement: [0.34641, -0.2, 0.0]
  start: 1.0
  duration: 2.0
duration: 4.0
