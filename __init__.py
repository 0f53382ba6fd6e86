"""coopdrake: cooperative multi-arm manipulation control on Drake.

Subpackages, each importing only those before it: ``coopdrake.systems``
(LeafSystems and the numpy math they wrap), ``coopdrake.diagrams`` (the
scenario schema and the diagram builders), ``coopdrake.analysis`` (the
allocator's stability), ``coopdrake.experiments`` (the application: the
``coopdrake`` commands, runner, checks, sweeps) and ``coopdrake.models``
(the ``coopdrake_models`` Drake package).
"""

from importlib.metadata import PackageNotFoundError, version

try:
    __version__ = version("coopdrake")
except PackageNotFoundError:  # imported from a checkout that was never installed
    __version__ = "0+unknown"
