"""coopdrake: cooperative multi-arm manipulation control on Drake.

Subpackages: ``coopdrake.systems`` (LeafSystems and the numpy math they wrap),
``coopdrake.diagrams`` (diagram builders, experiments, the ``coopdrake``
command) and ``coopdrake.models`` (the ``coopdrake_models`` Drake package).
"""

from importlib.metadata import PackageNotFoundError, version

try:
    __version__ = version("coopdrake")
except PackageNotFoundError:  # imported from a checkout that was never installed
    __version__ = "0+unknown"
