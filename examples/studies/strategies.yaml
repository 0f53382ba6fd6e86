# The allocation strategies side by side on the Sec. V beam, the capacity
# drop, the three-arm reach-out carry and the two Pandas holding the beam.
#   coopdrake compare examples/studies/strategies.yaml --trials 4 --workers 2
strategies:                 # name -> an allocation block
  zero_offset: !WeightedInverse {}          # Proposition 1's zero-offset weights
  dynamic: !DynamicNullSpace {}
  moore_penrose: !MoorePenrose {}
  qp: !LimitQP {}
  qp_rate: !LimitQP {max_rate: [50, 50, 50, 5, 5, 5]}
  minimum_effort: !MinimumEffort {}
scenarios:                  # name -> a command, a scenario file, overrides
  beam: {command: hold, scenario: ../scenarios/sec_v_beam.yaml, overrides: {duration: 3.0}}
  drop: {command: capacity-drop, overrides: {duration: 3.0}}
  reach_out: {command: carry, scenario: ../scenarios/plate_reach_out.yaml}
  pandas: {command: hold, scenario: ../scenarios/beam_two_pandas.yaml, overrides: {duration: 3.0}}
trials: 8                   # error draws per (strategy, scenario), besides trial 0
seed: 0
