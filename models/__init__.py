"""coopdrake's robot and object models, one Drake package: coopdrake_models.

Every model is local (``package://coopdrake_models/...``); nothing is fetched
at run time (Drake's own drake_models package downloads and fails offline).
``configure_parser`` also registers the robot descriptions of PyPI's
``example-robot-data`` when it is installed (``coopdrake[robots]``), under the
name its URDFs use, ``package://example-robot-data/...``, and any package a
scenario lists in ``package_paths``.
"""

import importlib.metadata
from pathlib import Path

from pydrake.multibody.parsing import PackageMap, Parser

PACKAGE_NAME = "coopdrake_models"
PACKAGE_XML = Path(__file__).resolve().with_name("package.xml")
#: example-robot-data's folder inside its wheel, and the package name its
#: URDFs give their meshes (its package.xml says example_robot_descriptions).
ROBOT_DATA = ("example-robot-data", "cmeel.prefix/share/example-robot-data")


def robot_data_folder() -> Path | None:
    """example-robot-data's files, or None when it is not installed."""
    distribution, folder = ROBOT_DATA
    try:
        path = Path(importlib.metadata.distribution(distribution).locate_file(folder))
    except importlib.metadata.PackageNotFoundError:
        return None
    return path if path.is_dir() else None


def configure_package_map(package_map: PackageMap, package_paths=()) -> PackageMap:
    """Registers coopdrake_models, example-robot-data (when installed) and
    each of ``package_paths`` (a package.xml, or a folder searched for
    them) with ``package_map``; returns it."""
    if not package_map.Contains(PACKAGE_NAME):
        package_map.AddPackageXml(str(PACKAGE_XML))
    robot_data = robot_data_folder()
    if robot_data is not None and not package_map.Contains(ROBOT_DATA[0]):
        package_map.Add(ROBOT_DATA[0], str(robot_data))
    for path in map(Path, package_paths):
        if path.is_dir():
            package_map.PopulateFromFolder(str(path))
        else:
            package_map.AddPackageXml(str(path))
    return package_map


def configure_parser(parser: Parser, package_paths=()) -> Parser:
    """``configure_package_map`` on ``parser``'s package map; returns it."""
    configure_package_map(parser.package_map(), package_paths)
    return parser


def model_url(filename: str) -> str:
    """``package://coopdrake_models/<filename>``."""
    return f"package://{PACKAGE_NAME}/{filename}"
