"""Adding a model file to a plant, parsed once per process where it can be.

Drake's SDFormat parser spends ~35 ms on every *file* it opens, and ~2 ms
on the same text given as a string (measured on the arm SDFs of
``models/``); a sweep worker builds the same arms case after case. So the
text of an SDF file is read once per process, keyed by its resolved path,
size and modification time (an edited file is read again), and parsed from
that text. What is cached is the file's text, never a plant: a believed
model with calibration errors differs from the true one only in the poses
the builders weld it at, so no perturbed model can be confused with the
true one.

A file that names other files by relative paths (``<uri>``, ``<include>``)
is parsed from the file, where those paths resolve; URDF files too (Drake
parses them in well under 1 ms). ``caching(False)`` parses every file from
disk (the tests compare both ways).
"""

import contextlib
import functools
import math
import os
import re
from xml.etree import ElementTree

#: Whether add_model parses cached SDF text (see ``caching``).
_CACHING = [True]
#: A relative file reference in an SDF: a <uri> without a scheme.
_RELATIVE_URI = re.compile(r"<uri>\s*(?![A-Za-z][A-Za-z0-9+.-]*://)")


@contextlib.contextmanager
def caching(enabled: bool):
    """Within the block, add_model parses cached text (True) or always the
    file (False)."""
    before = _CACHING[0]
    _CACHING[0] = enabled
    try:
        yield
    finally:
        _CACHING[0] = before


@functools.lru_cache(maxsize=32)
def sdf_text(path: str, size: int, mtime_ns: int) -> str | None:
    """The SDF file's text, or None when it names files by relative paths."""
    with open(path, encoding="utf-8") as file:
        text = file.read()
    return None if _RELATIVE_URI.search(text) else text


def add_model(parser, url: str):
    """``parser.AddModels(url=url)`` of a file with exactly one model; returns
    its model instance (RuntimeError from Drake when it does not parse)."""
    text = None
    if _CACHING[0] and url.endswith(".sdf"):
        path = parser.package_map().ResolveUrl(url)
        status = os.stat(path)
        text = sdf_text(path, status.st_size, status.st_mtime_ns)
    if text is None:
        (instance,) = parser.AddModels(url=url)
    else:
        (instance,) = parser.AddModelsFromString(text, "sdf")
    return instance


#: The inertia entries of a URDF <inertia> (attributes) or SDF <inertia>
#: (child elements), kg·m².
_INERTIA_ENTRIES = ("ixx", "iyy", "izz", "ixy", "ixz", "iyz")


def inertial_problem(path: str) -> str | None:
    """The first link of a URDF or SDF file whose <inertial> has a mass not
    finite or < 0, or an inertia not finite, as a short phrase; None when
    none has (or the file is not XML: Drake's parser reports that). Drake
    replaces such an inertial with a default and only warns, so the file's
    bad mass would otherwise simulate."""
    try:
        root = ElementTree.parse(path).getroot()
    except (ElementTree.ParseError, OSError):
        return None
    for link in root.iter("link"):
        inertial = link.find("inertial")
        if inertial is None:
            continue
        mass = _inertial_value(inertial.find("mass"))
        inertia = inertial.find("inertia")
        entries = [_inertial_value(inertia, name) for name in _INERTIA_ENTRIES]
        problem = _inertia_problem(mass, entries)
        if problem:
            return f"link {link.get('name')!r}: {problem}"
    return None


def _inertial_value(element, name: str | None = None) -> float:
    """A number of an <inertial> element: its ``value`` attribute (URDF) or
    text (SDF), or its child/attribute ``name``; 0 where absent."""
    if element is None:
        return 0.0
    if name is not None:
        text = element.get(name)
        child = element.find(name)
        text = text if text is not None else (child.text if child is not None else "0")
    else:
        text = element.get("value", element.text)
    try:
        return float(text)
    except (TypeError, ValueError):
        return math.nan


def _inertia_problem(mass: float, entries: list[float]) -> str | None:
    """What is wrong with a link's mass (kg) and inertia entries (kg·m²):
    Drake would replace them silently. (Inertias that break the triangle
    inequality, common in shipped descriptions, Drake warns about itself.)"""
    if not (math.isfinite(mass) and mass >= 0.0):
        return f"mass {mass:g} kg (must be finite and >= 0)"
    if not all(math.isfinite(value) for value in entries):
        return f"inertia {entries} kg·m² (must be finite)"
    return None
