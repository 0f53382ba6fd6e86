# Sec. V of Zambelli Bais et al. (IROS 2015): two 7-DoF arms hold the 1 m,
# 3.405 kg beam at (0, -+0.4, 0) m from its center of mass. Units: m, rad, s,
# N, N·m. This file equals diagrams.scenario.Scenario() with its default strategy
# (tests check it).
arms:
- name: arm1
  model: package://coopdrake_models/arm7.sdf
  X_WA:
    translation: [0.0, -0.4, 0.0]
    rotation: {}
  q_nominal: [0.0, 0.2, 0.0, -1.8, 0.0, 1.15, 0.0]
  grasp_frame: grasp1
- name: arm2
  model: package://coopdrake_models/arm7_light.sdf
  X_WA:
    translation: [0.0, 0.4, 0.0]
    rotation: {}
  q_nominal: [0.0, -0.33, 0.0, -2.3, 0.0, 1.95, 0.0]
  grasp_frame: grasp2
object_model: package://coopdrake_models/beam.sdf
X_WO:
  translation: [0.45, 0.0, 0.4]
  rotation: {}
# The weighted inverse of eq. (12) (the default strategy) with beta not set:
# hold-beam runs the three distributions of Sec. V, hold the zero-offset
# weights of Proposition 1 (here 0.5, 0.5).
allocation: !WeightedInverse {}
impedance:
  stiffness: [1500.0, 1500.0, 1500.0, 60.0, 60.0, 60.0]
  damping: [80.0, 80.0, 80.0, 4.0, 4.0, 4.0]
  nullspace_stiffness: 10.0
  nullspace_damping: 2.0
duration: 5.0
time_step: 0.001
# Drake's SimulatorConfig: fixed-step explicit Euler for the continuous
# state of the dynamic allocator.
simulator_config:
  integration_scheme: explicit_euler
  max_step_size: 0.001
  use_error_control: false
