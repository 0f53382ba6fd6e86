from tests.examples import run_example


def test_table1_prints_the_computed_rows():
    output = run_example("table1.py").stdout
    assert "A h_1 computed            0.000    6.087" in output
    assert (
        "C h_1 computed            0.000    7.000    0.000    0.000    0.000    4.000"
        in output
    )
    assert "22.591  10.812      3.298   1.413" in output
