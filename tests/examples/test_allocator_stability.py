from tests.examples import run_example


def test_allocator_stability_example_reports_both_cases_stable():
    output = run_example("allocator_stability.py").stdout
    assert output.count("stable: True") == 2
    assert "26.007" in output and "7.396" in output
