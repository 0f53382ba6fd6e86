"""Robot descriptions as they ship from ROS packages, made loadable by Drake.

Two things in most ROS descriptions stop Drake's parser from adding two arms
of one file to a plant, and neither is about the arm:

- **A ``world`` link** with one fixed joint to the arm's base. Drake takes
  that link for its own world, so the second arm's ``world_joint`` collides
  with the first's, and the scenario's weld at X_WA would be a second joint
  on the base. The link and its joint are left out; the weld takes the
  joint's place, at X_W,base = X_WA X_JB, where X_JB is the removed joint's
  ``<origin>``: X_WA is the pose of the description's own ``world`` frame.
- **Collision meshes Drake cannot use** (STL, DAE: Drake's collision meshes
  are OBJ, VTK or glTF). A welded grasp needs no collision geometry on the
  arm, so those ``<collision>`` elements are left out, and said so in one
  line. An arm with point contacts keeps every collision element of the
  bodies that may touch the object.

The file is read, edited as XML in memory and parsed from that text; its
relative mesh paths are made absolute first, so they resolve as they would
from the file. A description that needs neither edit is parsed from its
file, as before.

Notation: W world, J the description's ``world`` frame, B the arm's base.
"""

import contextlib
import hashlib
import io
import logging
import os
import re
import xml.etree.ElementTree as ElementTree
from collections import Counter
from dataclasses import dataclass, field
from pathlib import Path

from pydrake.math import RigidTransform, RollPitchYaw

from coopdrake.diagrams.model_files import add_model

#: Mesh formats Drake's collision geometry accepts.
COLLISION_MESH_FORMATS = (".obj", ".vtk", ".gltf")
#: Mesh formats Drake's Meshcat shows (others it leaves out of the replay).
VISUAL_MESH_FORMATS = (".obj", ".gltf", ".dae")
#: The link name Drake reserves for its own world.
WORLD_LINK = "world"


@dataclass(frozen=True)
class WorldJoint:
    """The fixed joint that tied a description's ``world`` link to its base:
    the base link's name and the joint's origin X_JB."""

    name: str
    base_link: str
    X_JB: RigidTransform


@dataclass
class PreparedDescription:
    """A description to parse: ``text`` (None: parse the file itself), the
    ``world_joint`` left out (or None), and the notes to show the user."""

    text: str | None
    world_joint: WorldJoint | None = None
    notes: list[str] = field(default_factory=list)


def prepare_urdf(
    path: str, *, keep_collision_of=None, resolve=None
) -> PreparedDescription:
    """The URDF at ``path`` with its ``world`` link and joint, and the
    collision meshes Drake cannot use, left out, and its visual meshes in
    formats Meshcat cannot show replaced by OBJ copies (module docstring).

    Args:
        keep_collision_of: link names whose collision elements stay as they
            are (point contacts); None keeps none.
        resolve: a mesh URL (``package://``) to its file's path (a
            PackageMap's ``ResolveUrl``); None converts no visual mesh.

    Raises:
        ValueError: when the ``world`` link has other than one fixed joint to
            one child link.
    """
    try:
        root = ElementTree.parse(path).getroot()
    except (ElementTree.ParseError, OSError):
        return PreparedDescription(None)  # Drake's parser says what is wrong
    world_joint = _remove_world_link(root)
    dropped = _remove_unusable_collisions(root, set(keep_collision_of or ()))
    _absolute_mesh_paths(root, os.path.dirname(os.path.abspath(path)))
    converted, unconverted = _visible_visual_meshes(root, resolve)
    if world_joint is None and not dropped and not converted:
        return PreparedDescription(None)
    notes = []
    if unconverted:
        notes.append(
            f"{unconverted} visual meshes Meshcat cannot show stay out of the"
            " replay (their package is unknown, or trimesh is not installed:"
            " coopdrake[robots])"
        )
    if dropped:
        formats = ", ".join(sorted(dropped))
        notes.append(
            f"{os.path.basename(path)}: left out {sum(dropped.values())} collision"
            f" meshes Drake cannot use ({formats}); a welded grasp needs none"
        )
    return PreparedDescription(
        ElementTree.tostring(root, encoding="unicode"), world_joint, notes
    )


def _remove_world_link(root) -> WorldJoint | None:
    """Removes the ``world`` link and its joint from ``root``; the joint."""
    links = [link for link in root.findall("link") if link.get("name") == WORLD_LINK]
    if not links:
        return None
    joints = [
        joint
        for joint in root.findall("joint")
        if WORLD_LINK in (_link_of(joint, "parent"), _link_of(joint, "child"))
    ]
    if len(joints) != 1 or joints[0].get("type") != "fixed":
        raise ValueError(
            f"its {WORLD_LINK!r} link must have exactly one fixed joint to the arm's"
            f" base, it has {len(joints)} joint(s)"
            f" ({', '.join(j.get('type', '?') for j in joints)})"
        )
    (joint,) = joints
    if _link_of(joint, "parent") != WORLD_LINK:
        raise ValueError(
            f"joint {joint.get('name')!r}: {WORLD_LINK} must be its parent"
        )
    root.remove(links[0])
    root.remove(joint)
    return WorldJoint(joint.get("name"), _link_of(joint, "child"), _origin(joint))


def _link_of(joint, tag: str) -> str | None:
    element = joint.find(tag)
    return None if element is None else element.get("link")


def _origin(element) -> RigidTransform:
    """X_PC of a URDF ``<origin xyz rpy>`` (identity where absent)."""
    origin = element.find("origin")
    if origin is None:
        return RigidTransform()
    xyz = [float(value) for value in origin.get("xyz", "0 0 0").split()]
    rpy = [float(value) for value in origin.get("rpy", "0 0 0").split()]
    return RigidTransform(RollPitchYaw(rpy), xyz)


def _remove_unusable_collisions(root, kept_links: set) -> dict:
    """Removes every ``<collision>`` whose mesh Drake cannot use, except on
    ``kept_links``; the count left out per file extension."""
    dropped = {}
    for link in root.findall("link"):
        if link.get("name") in kept_links:
            continue
        for collision in link.findall("collision"):
            mesh = collision.find("geometry/mesh")
            if mesh is None:
                continue
            extension = os.path.splitext(mesh.get("filename", ""))[1].lower()
            if extension not in COLLISION_MESH_FORMATS:
                link.remove(collision)
                key = extension or "(no extension)"
                dropped[key] = dropped.get(key, 0) + 1
    return dropped


def _visible_visual_meshes(root, resolve) -> tuple[int, int]:
    """Each ``<visual>`` mesh Meshcat cannot show pointed at its OBJ copy
    (``visible_mesh``); (how many were converted, how many could not be:
    no mesh library, or no ``resolve``)."""
    converted = unconverted = 0
    for link in root.findall("link"):
        for mesh in link.findall("visual/geometry/mesh"):
            filename = mesh.get("filename", "")
            if os.path.splitext(filename)[1].lower() in VISUAL_MESH_FORMATS:
                continue
            try:
                source = _mesh_file(filename, resolve)
                mesh.set("filename", "file://" + visible_mesh(source))
                converted += 1
            except (ImportError, LookupError):
                unconverted += 1
    return converted, unconverted


def _mesh_file(filename: str, resolve) -> str:
    """The path of the mesh file ``filename`` names (LookupError: none)."""
    if filename.startswith("file://"):
        return filename.removeprefix("file://")
    if "://" not in filename:
        return filename
    if resolve is None:
        raise LookupError(filename)
    try:
        return resolve(filename)
    except RuntimeError as error:  # Drake's PackageMap: unknown package
        raise LookupError(filename) from error


def mesh_cache_folder() -> Path:
    """Where converted meshes are kept, outside any checkout:
    ``$XDG_CACHE_HOME/coopdrake/meshes`` (``~/.cache`` by default)."""
    cache = os.environ.get("XDG_CACHE_HOME") or os.path.expanduser("~/.cache")
    return Path(cache) / "coopdrake" / "meshes"


def visible_mesh(path: str) -> str:
    """An OBJ copy of the mesh file at ``path`` (STL and the like), made
    once and kept in ``mesh_cache_folder()`` under the hash of the file's
    bytes, so that an edited file is converted again; its path.

    Raises:
        ImportError: without trimesh (the ``robots`` extra).
    """
    data = Path(path).read_bytes()
    target = mesh_cache_folder() / f"{hashlib.sha256(data).hexdigest()[:32]}.obj"
    if not target.exists():
        import trimesh

        mesh = trimesh.load(
            io.BytesIO(data), file_type=os.path.splitext(path)[1][1:].lower(),
            force="mesh",
        )  # fmt: skip
        text = trimesh.exchange.obj.export_obj(mesh, include_texture=False)
        target.parent.mkdir(parents=True, exist_ok=True)
        partial = target.with_suffix(f".{os.getpid()}.partial")
        partial.write_text(text)
        os.replace(partial, target)  # atomic: concurrent workers agree
    return str(target)


def _absolute_mesh_paths(root, folder: str) -> None:
    """Mesh filenames without a scheme, made ``file://`` URIs against
    ``folder`` (text parsed from a string has no folder of its own)."""
    for mesh in root.iter("mesh"):
        filename = mesh.get("filename", "")
        if "://" not in filename:  # text parsed from a string takes URIs
            mesh.set("filename", "file://" + os.path.join(folder, filename))


#: The logger of the one-line summary of each model file's parse.
PARSE_LOGGER = "coopdrake.parsing"
#: Every file this process has parsed through ``add_description``, with
#: each of Drake's warnings on it in full (summarised once per file).
PARSER_WARNINGS: dict[str, list[str]] = {}
#: What a Drake parser warning is about: the tag, attribute or element it
#: names (first match wins).
_WARNING_SUBJECTS = (
    re.compile(r"tag '(\w+)'"),
    re.compile(r"'(\w+)' attribute"),
    re.compile(r"a (\w+) element"),
    re.compile(r"'(\w+)'"),
)


def add_description(parser, url: str, *, keep_collision_of=None):
    """Adds the one model of the file at ``url`` (``model_files.add_model``),
    a URDF first made loadable by ``prepare_urdf``; (its model instance,
    the WorldJoint left out or None).

    Drake's parser warnings are summarised in one line per file (counts and
    tag names, once per process); ``PARSER_WARNINGS`` keeps them in full.
    """
    path = _resolved_path(parser.package_map(), url)
    prepared = PreparedDescription(None)
    if path.lower().endswith(".urdf"):
        prepared = prepare_urdf(
            path,
            keep_collision_of=keep_collision_of,
            resolve=parser.package_map().ResolveUrl,
        )
    warnings = []
    with _captured_drake_warnings(warnings):
        if prepared.text is None:
            instance = add_model(parser, url)
        else:
            (instance,) = parser.AddModelsFromString(prepared.text, "urdf")
    _summarise(path, prepared.notes, warnings)
    return instance, prepared.world_joint


def _resolved_path(package_map, url: str) -> str:
    if url.startswith("file://"):
        return url.removeprefix("file://")
    return package_map.ResolveUrl(url) if "://" in url else url


@contextlib.contextmanager
def _captured_drake_warnings(records: list):
    """Drake's log records while parsing, kept in ``records`` instead of
    printed."""

    class Keep(logging.Handler):
        def emit(self, record):
            records.append(record.getMessage())

    logger, handler = logging.getLogger("drake"), Keep(logging.WARNING)
    propagate, logger.propagate = logger.propagate, False
    logger.addHandler(handler)
    try:
        yield
    finally:
        logger.removeHandler(handler)
        logger.propagate = propagate


def _summarise(path: str, notes: list[str], warnings: list[str]) -> None:
    """One line for the file's notes and Drake's warnings, once per process."""
    if path in PARSER_WARNINGS:
        return
    PARSER_WARNINGS[path] = list(warnings)
    kinds = Counter(map(warning_subject, warnings))
    parts = list(notes)
    if warnings:
        counted = ", ".join(f"{count} x {kind}" for kind, count in kinds.most_common())
        parts.append(f"Drake's parser ignored {counted}")
    if parts:
        name = os.path.basename(path)
        text = "; ".join(part.removeprefix(f"{name}: ") for part in parts)
        logging.getLogger(PARSE_LOGGER).warning(f"{name}: {text}")


def warning_subject(warning: str) -> str:
    """The tag, attribute or element a Drake parser warning is about
    (``safety_controller``), or "other"."""
    for pattern in _WARNING_SUBJECTS:
        match = pattern.search(warning)
        if match:
            return match.group(1)
    return "other"
