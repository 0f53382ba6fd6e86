# The Sec. V beam held by an 80/20 split of your own: a custom strategy
# from a file beside this one (no PYTHONPATH needed; the path is relative
# to this file). It is fed the scenario's wrench limits and checked
# against them.
#   coopdrake hold --scenario examples/scenarios/beam_proportional_split.yaml
#   coopdrake capacity-drop --scenario examples/scenarios/beam_proportional_split.yaml
allocation: !Custom
  factory: ../strategies/proportional_split.py:proportional_split
  parameters: {shares: [0.8, 0.2]}
