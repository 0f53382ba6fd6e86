"""Typed YAML configuration, the way Drake loads it, with one-line errors.

``pydrake.common.yaml.yaml_load_typed`` does the loading: dataclasses (and
Drake's own config structs such as ``SimulatorConfig``), lists, optional
fields and tagged unions (``limits: !ScriptedLimits {...}``). Before it runs,
``check_schema`` walks the composed YAML against the schema so that an
unknown key or tag is reported with its dotted path (``dynamic_allocation.
limits: unknown tag !NoSuchLimits (one of !ConfigurationLimits,
!ScriptedLimits, !JointTorqueLimits)``); ``override_node`` turns dotted-path
overrides into a YAML tree that ``yaml_load_typed(..., defaults=base)``
layers onto a loaded configuration.

Everything here works on ``yaml.Node`` trees (``yaml.compose``), so Drake's
tags (``!Rpy``) pass through untouched.

A field typed ``PlainData`` (a custom strategy's ``parameters``) holds
numbers, lists and mappings of those, in any shape. Drake's typed loader has
no such type, so ``load_typed`` and ``dump_typed`` read and write those
fields themselves, around it.
"""

import copy
import dataclasses
import io
import re
import types
import typing

import numpy as np
import yaml
from pydrake.common.yaml import yaml_dump_typed, yaml_load_typed

#: A composed YAML document larger than this many nodes is refused: aliases
#: make a few bytes of text expand into any number of values.
MAX_NODES = 200_000

#: The type of a field of plain data: a mapping of names to numbers, lists
#: and mappings of those, any shape (``parameters: {shares: [0.8, 0.2]}``).
PlainData = dict[str, object]

_MAP = "tag:yaml.org,2002:map"
_NULL = "tag:yaml.org,2002:null"
#: libyaml's C parser and emitter where PyYAML has them: the same node trees
#: and text, several times faster (a sweep composes and serializes every
#: case's scenario).
_LOADER = getattr(yaml, "CSafeLoader", yaml.SafeLoader)
_DUMPER = getattr(yaml, "CSafeDumper", yaml.SafeDumper)


def compose(text: str) -> yaml.MappingNode:
    """The YAML text as a node tree (an empty text is an empty mapping).

    Raises:
        yaml.YAMLError: malformed YAML.
        ValueError: a document that is not a mapping, that names a key twice
            in one mapping, or that expands into more than MAX_NODES values.
    """
    try:
        node = yaml.compose(text, Loader=_LOADER)
    except yaml.YAMLError:
        # The pure-Python parser's message (it names what it got instead).
        node = yaml.compose(text, Loader=yaml.SafeLoader)
    if node is None:
        return yaml.MappingNode(_MAP, [])
    if not isinstance(node, yaml.MappingNode):
        raise ValueError("must be a mapping of keys to values")
    if node_size(node) > MAX_NODES:
        raise ValueError(
            f"expands into more than {MAX_NODES} values (YAML aliases?); refused"
        )
    check_unique_keys(node)
    return node


def check_unique_keys(node: yaml.Node) -> None:
    """Raises ValueError at the first mapping that names a key twice (YAML
    would keep the last one silently)."""
    seen, stack = set(), [node]
    while stack:
        current = stack.pop()
        if id(current) in seen:
            continue
        seen.add(id(current))
        if isinstance(current, yaml.SequenceNode):
            stack.extend(current.value)
        elif isinstance(current, yaml.MappingNode):
            lines = {}
            for key, value in current.value:
                if isinstance(key, yaml.ScalarNode) and key.value in lines:
                    raise ValueError(
                        f"duplicate key {key.value!r} at line"
                        f" {key.start_mark.line + 1} (first at line"
                        f" {lines[key.value]})"
                    )
                if isinstance(key, yaml.ScalarNode):
                    lines[key.value] = key.start_mark.line + 1
                stack.append(value)


def read_file(path) -> tuple[str, yaml.MappingNode]:
    """A YAML file's text and node tree (``compose``).

    Raises:
        ValueError: no such file, a duplicate key, or a document that
            expands into more than MAX_NODES values (YAML aliases).
        yaml.YAMLError: malformed YAML.
    """
    if not path.is_file():
        raise ValueError("no such file")
    text = path.read_text()
    return text, compose(text)


def node_size(node: yaml.Node, limit: int = MAX_NODES) -> int:
    """How many values ``node`` expands into, aliases counted every time they
    are used; stops counting past ``limit``."""
    count, stack = 0, [node]
    while stack and count <= limit:
        current = stack.pop()
        count += 1
        if isinstance(current, yaml.SequenceNode):
            stack.extend(current.value)
        elif isinstance(current, yaml.MappingNode):
            for key, value in current.value:
                stack.extend((key, value))
    return count


def to_text(node: yaml.Node) -> str:
    return yaml.serialize(node, Dumper=_DUMPER)


def value_node(value) -> yaml.Node:
    """Plain Python data (numbers, strings, lists, dicts) as a YAML node."""
    return yaml.SafeDumper(io.StringIO()).represent_data(value)


def mapping_get(node: yaml.MappingNode, key: str) -> yaml.Node | None:
    for key_node, value in node.value:
        if key_node.value == key:
            return value
    return None


def mapping_set(node: yaml.MappingNode, key: str, value: yaml.Node) -> None:
    for index, (key_node, _) in enumerate(node.value):
        if key_node.value == key:
            node.value[index] = (key_node, value)
            return
    node.value.append((value_node(key), value))


def mapping_pop(node: yaml.MappingNode, key: str) -> yaml.Node | None:
    for index, (key_node, value) in enumerate(node.value):
        if key_node.value == key:
            del node.value[index]
            return value
    return None


def field_types(schema) -> dict | None:
    """{field name: type} of a dataclass or a Drake config struct, else None."""
    if dataclasses.is_dataclass(schema):
        hints = typing.get_type_hints(schema)
        return {f.name: hints[f.name] for f in dataclasses.fields(schema)}
    drake_fields = getattr(schema, "__fields__", None)
    if drake_fields is not None and isinstance(schema, type):
        # Plain scalars are checked here, the rest by Drake (its messages
        # pass through ``without_values``).
        return {f.name: f.type if f.type in SCALARS else None for f in drake_fields}
    return None


#: What a scalar field must hold, in words.
SCALARS = {float: "a number", int: "a whole number", bool: "true or false", str: "text"}


def union_options(kind) -> tuple:
    """The alternatives of a union (None left out), or (kind,)."""
    if typing.get_origin(kind) in (typing.Union, types.UnionType):
        return tuple(option for option in typing.get_args(kind) if option is not None)
    return (kind,)


def _tag_name(option) -> str:
    return f"!{option.__name__}"


def check_schema(node: yaml.Node, schema, where: str = "", found=None) -> None:
    """Raises ValueError naming the dotted path of the first unknown key or
    unknown tag in ``node`` for ``schema``, of a value that must be a
    mapping and is not, of numbers (``np.ndarray`` fields) that are not
    numbers, or of plain data (``PlainData`` fields) that is not numbers,
    lists and mappings; types and values are left to ``yaml_load_typed``
    and to the validators. ``found``, a list, collects the (mapping node,
    key) of every ``PlainData`` field present."""
    if schema is np.ndarray:
        _check_numbers(node, where)
        return
    if schema == PlainData:
        if not isinstance(node, yaml.MappingNode):
            raise ValueError(f"{where or 'the file'} must map names to values")
        _check_plain(node, where)
        return
    if _is_null(node, schema):
        return
    options = [option for option in union_options(schema) if option is not type(None)]
    if len(options) == 1 and options[0] in SCALARS:
        _check_scalar(node, options[0], where)
        return
    if len(options) == 1 and typing.get_origin(options[0]) is list:
        if not isinstance(node, yaml.SequenceNode):
            raise ValueError(f"{where or 'the file'} must be a list")
        (item,) = typing.get_args(options[0]) or (None,)
        for index, child in enumerate(node.value):
            path = f"{where}[{item_label(child, index)}]"
            check_schema(child, item, path, found)
        return
    if typing.get_origin(schema) is dict:
        _check_dict(node, schema, where, found)
        return
    structs = [option for option in options if field_types(option) is not None]
    if not structs or _is_null(node, schema):
        return
    if not isinstance(node, yaml.MappingNode):
        raise ValueError(
            f"{where or 'the file'} must be a mapping of keys to values, got"
            f" {_kind_of(node)}"
        )
    _check_struct(node, structs, where, found)


def _kind_of(node: yaml.Node) -> str:
    """What a node holds, in words (never its text: errors quote no file)."""
    if isinstance(node, yaml.SequenceNode):
        return "a list"
    if isinstance(node, yaml.MappingNode):
        return "a mapping"
    value = yaml.safe_load(to_text(node))
    if isinstance(value, bool):
        return "true or false"
    return "text" if _number(node) is None else "a number"


def _number(node: yaml.ScalarNode):
    """The number a scalar reads as, or None: YAML's numbers, and plain
    scalars such as ``1e-9`` that YAML 1.1 calls text but Drake's loader
    reads as numbers."""
    value = yaml.safe_load(to_text(node))
    if isinstance(value, bool):
        return None
    if isinstance(value, int | float):
        return value
    if isinstance(value, str) and not node.style:  # plain, not quoted
        for kind in (int, float):
            try:
                return kind(value)
            except ValueError:
                continue
    return None


def _check_scalar(node: yaml.Node, kind: type, where: str) -> None:
    """A value of a scalar field: one scalar of the right kind."""
    got = _kind_of(node)
    fits = {
        float: got == "a number",
        int: got == "a number" and isinstance(_number(node), int),
        bool: got == "true or false",
        # A quoted scalar is text; a plain one must not read as a number or
        # a boolean (Drake's loader refuses those for a string, naming only
        # the key, not its path).
        str: isinstance(node, yaml.ScalarNode) and (bool(node.style) or got == "text"),
    }[kind]
    if not fits:
        raise ValueError(f"{where or 'the file'} must be {SCALARS[kind]}, got {got}")


def item_label(node: yaml.Node, index: int) -> str:
    """How a path names a list item: by its ``name`` where it has one
    (``arms[left]``), else by its index."""
    if isinstance(node, yaml.MappingNode):
        name = mapping_get(node, "name")
        if isinstance(name, yaml.ScalarNode) and name.value:
            return name.value
    return str(index)


def _is_null(node, schema) -> bool:
    """A null where the schema allows None."""
    optional = type(None) in typing.get_args(schema)
    return optional and isinstance(node, yaml.ScalarNode) and node.tag == _NULL


def _check_numbers(node, where: str) -> None:
    values = node.value if isinstance(node, yaml.SequenceNode) else [node]
    for value in values:
        if isinstance(value, yaml.SequenceNode):
            _check_numbers(value, where)
            continue
        number = yaml.safe_load(to_text(value)) if value.tag != _NULL else None
        if isinstance(number, bool) or not isinstance(number, int | float):
            raise ValueError(f"{where} must be numbers, got {_kind_of(value)}")


def _check_plain(node: yaml.Node, where: str) -> None:
    """Plain data: untagged numbers, lists and mappings of those."""
    if node.tag.startswith("!"):
        raise ValueError(f"{where} takes no tag, got {node.tag}")
    if isinstance(node, yaml.MappingNode):
        for key_node, child in node.value:
            _check_plain(child, f"{where}.{key_node.value}")
    elif isinstance(node, yaml.SequenceNode):
        for index, child in enumerate(node.value):
            _check_plain(child, f"{where}[{index}]")
    elif _number(node) is None:
        raise ValueError(
            f"{where} must be a number, or a list or mapping of numbers, got"
            f" {_kind_of(node)}"
        )


def plain_value(node: yaml.Node):
    """The Python data of a checked plain-data node (``_check_plain``):
    dicts, lists, ints and floats."""
    if isinstance(node, yaml.MappingNode):
        return {key.value: plain_value(child) for key, child in node.value}
    if isinstance(node, yaml.SequenceNode):
        return [plain_value(child) for child in node.value]
    return _number(node)


def _check_dict(node, schema, where: str, found) -> None:
    if not isinstance(node, yaml.MappingNode):
        if _is_null(node, schema):
            return
        raise ValueError(f"{where or 'the file'} must map names to entries")
    _, item = typing.get_args(schema) or (None, None)
    for key_node, child in node.value:
        path = f"{where}.{key_node.value}" if where else key_node.value
        check_schema(child, item, path, found)


def _check_struct(node, structs, where: str, found) -> None:
    """A mapping against one of ``structs`` (by its tag), key by key."""
    chosen = structs[0]
    if len(structs) > 1 or node.tag != _MAP:
        tags = {_tag_name(option): option for option in structs}
        if node.tag != _MAP:
            if node.tag not in tags:
                raise ValueError(
                    f"{where or 'the file'}: unknown tag {node.tag} (one of"
                    f" {', '.join(tags)})"
                )
            chosen = tags[node.tag]
    fields = field_types(chosen)
    for key_node, child in node.value:
        key = key_node.value
        path = f"{where}.{key}" if where else key
        if key not in fields:
            raise ValueError(
                f"{path}: unknown key (the keys of {where or 'the file'} are"
                f" {', '.join(fields)})"
            )
        if fields[key] == PlainData and found is not None:
            found.append((node, key))
        if fields[key] is not None:
            check_schema(child, fields[key], path, found)


def check_keys(node: yaml.MappingNode, keys, where: str = "") -> None:
    """Raises ValueError naming the dotted path of the first key of
    ``node`` (at ``where``) not in ``keys``."""
    for key_node, _ in node.value:
        if key_node.value not in keys:
            path = f"{where}.{key_node.value}" if where else key_node.value
            raise ValueError(
                f"{path}: unknown key (the keys of {where or 'the file'} are"
                f" {', '.join(keys)})"
            )


def load_typed(schema, node: yaml.MappingNode, *, defaults=None):
    """``yaml_load_typed`` of a checked node tree, layered onto ``defaults``.

    Raises:
        ValueError: one line naming the key (``check_schema``) or Drake's
            message for a value of the wrong type.
    """
    if node_size(node) > MAX_NODES:
        raise ValueError(
            f"expands into more than {MAX_NODES} values (YAML aliases?); refused"
        )
    # Drake's loader reads a copy without the plain-data fields; they are
    # set on what it returns (merged into the defaults' as Drake merges a
    # dict).
    without_plain, found = compose(to_text(node)), []
    check_schema(without_plain, schema, found=found)
    for mapping, key in found:
        mapping_pop(mapping, key)
    try:
        if defaults is None:
            loaded = yaml_load_typed(schema=schema, data=to_text(without_plain))
        else:
            loaded = yaml_load_typed(
                schema=schema, data=to_text(without_plain), defaults=defaults
            )
    except (RuntimeError, TypeError, ValueError, AssertionError) as error:
        raise ValueError(without_values(str(error))) from error
    for owner, name, mapping in _plain_fields(loaded, node):
        child = None if mapping is None else mapping_get(mapping, name)
        if child is not None:
            setattr(owner, name, {**getattr(owner, name), **plain_value(child)})
    return loaded


def dump_typed(value) -> str:
    """``yaml_dump_typed`` of ``value``, its plain-data fields included;
    ``load_typed`` reads it back."""
    blank = copy.deepcopy(value)
    for owner, name, _ in _plain_fields(blank, None):
        setattr(owner, name, {})
    tree = compose(yaml_dump_typed(blank))
    for (owner, name, _), (_, _, mapping) in zip(
        _plain_fields(value, None), _plain_fields(blank, tree), strict=True
    ):
        mapping_set(mapping, name, value_node(getattr(owner, name)))
    return to_text(tree)


def _plain_fields(value, node):
    """(owner, field name, owner's YAML mapping or None) of every
    ``PlainData`` field below ``value`` (dataclasses, lists and dicts of
    them), walking ``node``, the YAML of ``value``, alongside."""
    if dataclasses.is_dataclass(value) and not isinstance(value, type):
        mapping = node if isinstance(node, yaml.MappingNode) else None
        hints = typing.get_type_hints(type(value))
        for item in dataclasses.fields(value):
            if hints[item.name] == PlainData:
                yield value, item.name, mapping
            else:
                child = None if mapping is None else mapping_get(mapping, item.name)
                yield from _plain_fields(getattr(value, item.name), child)
    elif isinstance(value, list):
        nodes = node.value if isinstance(node, yaml.SequenceNode) else []
        for index, item in enumerate(value):
            yield from _plain_fields(item, nodes[index] if index < len(nodes) else None)
    elif isinstance(value, dict):
        mapping = node if isinstance(node, yaml.MappingNode) else None
        for key, item in value.items():
            child = None if mapping is None else mapping_get(mapping, str(key))
            yield from _plain_fields(item, child)


def without_values(message: str) -> str:
    """Drake's message for a value of the wrong type, in one line, with the
    field it names but not the value (errors quote no file's text)."""
    field = re.search(r"for '([A-Za-z_][A-Za-z0-9_]*)'", message)
    where = f"{field.group(1)}: " if field else ""
    return f"{where}a value of the wrong type for its field"


def override_node(base, overrides: dict) -> yaml.MappingNode:
    """A YAML tree that sets each dotted path of ``overrides`` (path -> plain
    value) and nothing else, for ``load_typed(..., defaults=base)``.

    Paths go through fields and list indices (``arms.1.X_WA.translation``).
    A list is replaced whole when loaded, so a path through a list index
    carries the base's other entries along.

    Raises:
        ValueError: naming a path that indexes past the end of a list or
            into something that is not a list.
    """
    base_tree = compose(dump_typed(base))
    tree = yaml.MappingNode(_MAP, [])
    for path, value in overrides.items():
        _set_path(tree, base_tree, str(path).split("."), value_node(value), str(path))
    return tree


def _set_path(tree, base_tree, parts, leaf, path) -> None:
    """Sets ``leaf`` at ``parts`` below ``tree``, copying lists from
    ``base_tree`` (the same place in the base) where a part is an index."""
    head, rest = parts[0], parts[1:]
    if isinstance(tree, yaml.SequenceNode):
        if not (head.isdigit() and int(head) < len(tree.value)):
            raise ValueError(f"{path}: no list entry {head} (it has {len(tree.value)})")
        index = int(head)
        if not rest:
            tree.value[index] = leaf
            return
        base_child = base_tree.value[index] if base_tree is not None else None
        _set_path(tree.value[index], base_child, rest, leaf, path)
        return
    if not isinstance(tree, yaml.MappingNode):
        raise ValueError(f"{path}: {head} is below a value that has no fields")
    if not rest:
        mapping_set(tree, head, leaf)
        return
    base_child = (
        mapping_get(base_tree, head)
        if isinstance(base_tree, yaml.MappingNode)
        else None
    )
    child = mapping_get(tree, head)
    if child is None:
        if isinstance(base_child, yaml.SequenceNode):
            child = yaml.compose(to_text(base_child), Loader=_LOADER)
        elif rest[0].isdigit():
            raise ValueError(f"{path}: {head} is not a list")
        else:
            tag = base_child.tag if isinstance(base_child, yaml.MappingNode) else _MAP
            child = yaml.MappingNode(tag, [])
        mapping_set(tree, head, child)
    _set_path(child, base_child, rest, leaf, path)
