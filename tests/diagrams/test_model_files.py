"""Model files parsed once per process: the same plant and the same results
to the bit, an edited file read again, relative references left to Drake."""

import os

from pydrake.multibody.parsing import Parser
from pydrake.multibody.plant import MultibodyPlant

from coopdrake.diagrams import model_files
from coopdrake.diagrams.model_files import add_model, caching
from coopdrake.experiments.runner import simulate_case
from coopdrake.models import configure_parser, model_url
from tests.cases import planned

SDF = """<?xml version="1.0"?>
<sdf version="1.9"><model name="block"><link name="body">
  <inertial><mass>{mass}</mass></inertial>{visual}
</link></model></sdf>
"""


def plant_with(url: str, *, cached: bool = True) -> MultibodyPlant:
    plant = MultibodyPlant(0.0)
    with caching(cached):
        add_model(configure_parser(Parser(plant)), url)
    plant.Finalize()
    return plant


def test_a_cached_model_is_the_same_plant():
    url = model_url("arm7_light.sdf")
    cached, parsed = plant_with(url), plant_with(url, cached=False)
    assert cached.num_positions() == parsed.num_positions() == 7 + 7  # floating
    context_a, context_b = cached.CreateDefaultContext(), parsed.CreateDefaultContext()
    assert (cached.CalcMassMatrix(context_a) == parsed.CalcMassMatrix(context_b)).all()
    assert (cached.GetEffortUpperLimits() == parsed.GetEffortUpperLimits()).all()


def test_results_are_the_same_to_the_bit_with_and_without_the_cache():
    scenario = planned(every={"duration": 0.3})
    summaries = []
    for cached in (False, True):
        with caching(cached):
            _, result = simulate_case(scenario, name="case")
        summary = dict(result.summary)
        for key in ("wall_seconds", "real_time_factor"):
            summary.pop(key)
        summaries.append((summary, result.log))
    (first, log_a), (second, log_b) = summaries
    assert first == second
    assert all((log_a[key] == log_b[key]).all() for key in log_a)


def test_an_edited_file_is_read_again(tmp_path):
    path = tmp_path / "block.sdf"
    path.write_text(SDF.format(mass=1.0, visual=""))
    url = path.as_uri()
    body = plant_with(url).GetBodyByName("body")
    assert body.default_mass() == 1.0
    path.write_text(SDF.format(mass=2.5, visual=""))
    os.utime(path, ns=(1, 10**18))  # a new modification time, whatever the clock
    assert plant_with(url).GetBodyByName("body").default_mass() == 2.5


def test_a_file_naming_files_by_relative_paths_is_parsed_from_the_file(tmp_path):
    visual = (
        "<visual name='v'><geometry><mesh><uri>block.obj</uri></mesh></geometry>"
        "</visual>"
    )
    path = tmp_path / "block.sdf"
    path.write_text(SDF.format(mass=1.0, visual=visual))
    (tmp_path / "block.obj").write_text("v 0 0 0\nv 1 0 0\nv 0 1 0\nf 1 2 3\n")
    stat = path.stat()
    assert model_files.sdf_text(str(path), stat.st_size, stat.st_mtime_ns) is None
    assert plant_with(path.as_uri()).HasBodyNamed("body")  # the mesh resolves
    packaged = visual.replace("block.obj", "package://coopdrake_models/block.obj")
    path.write_text(SDF.format(mass=1.0, visual=packaged))
    stat = path.stat()
    assert model_files.sdf_text(str(path), stat.st_size, stat.st_mtime_ns)
