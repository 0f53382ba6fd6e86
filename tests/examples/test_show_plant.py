import json

from tests.examples import run_example


def test_show_plant_writes_the_replay_graph_and_check(tmp_path):
    run_example("show_plant.py", "--out", str(tmp_path))
    check = json.loads((tmp_path / "plant_check.json").read_text())
    assert check["grasp_error_m"] < 1e-6 and check["grasp_error_rad"] < 1e-6
    assert check["beam_drift_m"] < 1e-3
    assert check["beam_mass_kg"] == 3.405
    for wrench in check["measured_wrenches"]:
        assert abs(wrench[2] - 16.70) < 0.02 * 16.70
    assert (tmp_path / "plant.html").stat().st_size > 100_000
    assert (tmp_path / "plant_diagram.svg").read_text().lstrip().startswith("<")


def test_show_plant_reports_an_unwritable_folder_in_one_line(tmp_path):
    blocker = tmp_path / "file"
    blocker.write_text("")
    result = run_example("show_plant.py", "--out", str(blocker / "x"), check=False)
    assert result.returncode == 2
    assert result.stderr.strip().count("\n") == 0 and "Traceback" not in result.stderr
