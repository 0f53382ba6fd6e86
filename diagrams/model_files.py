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
import os
import re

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
