# Load shares of the Sec. V beam: beta_1 from 0.3 to 0.8 in 6 steps, each with
# lambda = beta (empty), (1, 0) and (0, 1); 18 holds of 2 s.
#   coopdrake sweep examples/sweeps/load_shares.yaml --out sweep-out
command: hold
scenario: ../scenarios/sec_v_beam.yaml
overrides: {duration: 2.0}
grid:
  allocation.beta: [[0.3, 0.7], [0.4, 0.6], [0.5, 0.5], [0.6, 0.4], [0.7, 0.3],
                    [0.8, 0.2]]
  allocation.lam: [[], [1.0, 0.0], [0.0, 1.0]]
