"""coopdrake: cooperative multi-arm manipulation control on Drake.

Subpackages, imports pointing down only (``tests/test_layers.py``):
``coopdrake.systems`` (LeafSystems and the numpy math they wrap) is imported
by ``coopdrake.diagrams`` (the scenario schema and the diagram builders),
both by ``coopdrake.analysis`` (the allocator's stability and limit ramps),
and all three by ``coopdrake.experiments`` (the application: the scenario
pipeline, the ``coopdrake`` commands, runner, checks, sweeps, studies and
the LCM path). ``coopdrake.models`` (the ``coopdrake_models`` Drake package)
is data and imports nothing.
"""

from importlib.metadata import PackageNotFoundError, version

try:
    __version__ = version("coopdrake")
except PackageNotFoundError:  # imported from a checkout that was never installed
    __version__ = "0+unknown"
