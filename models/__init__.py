"""coopdrake's robot and object models, one Drake package: coopdrake_models.

Every model is local (``package://coopdrake_models/...``); nothing is fetched
at run time (Drake's own drake_models package downloads and fails offline).
"""

from pathlib import Path

from pydrake.multibody.parsing import Parser

PACKAGE_NAME = "coopdrake_models"
PACKAGE_XML = Path(__file__).resolve().with_name("package.xml")


def configure_parser(parser: Parser) -> Parser:
    """Registers coopdrake_models with ``parser``'s package map; returns it."""
    package_map = parser.package_map()
    if not package_map.Contains(PACKAGE_NAME):
        package_map.AddPackageXml(str(PACKAGE_XML))
    return parser


def model_url(filename: str) -> str:
    """``package://coopdrake_models/<filename>``."""
    return f"package://{PACKAGE_NAME}/{filename}"
