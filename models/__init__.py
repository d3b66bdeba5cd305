"""The project's models: URDFs and scenario files, found as ``package://navtrack/``."""

from pathlib import Path

from pydrake.multibody.parsing import Parser

MODELS_DIR = Path(__file__).resolve().parent
"""The folder that holds ``package.xml`` and every model of the package."""


def ConfigureParser(parser: Parser) -> None:
    """Registers the ``navtrack`` package so ``package://navtrack/...`` resolves.

    Args:
        parser: the Parser that will load navtrack models.
    """
    package_map = parser.package_map()
    if not package_map.Contains("navtrack"):
        package_map.AddPackageXml(str(MODELS_DIR / "package.xml"))


def load_arm(plant, urdf: str) -> None:
    """Adds the arm from a ``package://`` URL or a file path to `plant`.

    Args:
        plant: a MultibodyPlant, not yet finalized.
        urdf: ``package://navtrack/...`` or any path a Parser reads.
    """
    parser = Parser(plant)
    ConfigureParser(parser)
    if "://" in urdf:
        parser.AddModelsFromUrl(urdf)
    else:
        parser.AddModels(urdf)
