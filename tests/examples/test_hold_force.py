from tests.examples import run_example


def test_hold_force_example_prints_the_object_a_numbers():
    output = run_example("hold_force.py").stdout
    assert "beta_1 >= 2.488, beta_2 >= 0.577" in output
    assert "beta_1 >= 1.866, beta_2 >= 0.866" in output
    assert "alpha = [0.5 0.5]" in output
    assert "7.8% less squeeze energy" in output
