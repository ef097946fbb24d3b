"""The YAML of a scenario as a node tree, checked before it is typed: one line on malformed
YAML, on a key given twice (a loader keeps the last silently), and on ``holes:`` that is not a
list of hole ids (a string is read character by character, a mapping by its keys)."""
from __future__ import annotations

import yaml

from models.errors import InputError
from models.panel import duplicate_key


def _compose(text: str, source: str):
    """The YAML node tree (compose: Drake's !tags need no constructor); one line on bad YAML,
    and on a key given twice in one mapping (YAML forbids it; a loader would keep the last one
    silently and drop the first block of settings)."""
    try:
        node = yaml.compose(text)
    except yaml.YAMLError as e:
        mark = getattr(e, "problem_mark", None)
        where = f" at line {mark.line + 1}, column {mark.column + 1}" if mark else ""
        raise InputError(source, None, f"malformed YAML{where}: {getattr(e, 'problem', None) or e}") from None
    _no_duplicate_keys(node, source)
    _holes_are_ids(node, source)
    return node


def _no_duplicate_keys(node, source: str) -> None:
    dup = duplicate_key(node)
    if dup:
        raise InputError(source, dup[0], f"given twice (lines {dup[2]} and {dup[1]}): keep one")


def _holes_are_ids(node, source: str) -> None:
    """``holes:`` is a list of hole ids; a bare string would be read character by character and
    a mapping by its keys, each then other holes than meant."""
    h = _mapping_get(node, "holes")
    if h is None or (isinstance(h, yaml.ScalarNode) and h.value in ("", "~", "null", "[]")):
        return
    if not isinstance(h, yaml.SequenceNode):
        raise InputError(source, "holes", "must be a list of hole ids, e.g. holes: [P205, P204]")
    for i, v in enumerate(h.value):
        if not isinstance(v, yaml.ScalarNode) or v.value in ("", "~", "null"):
            raise InputError(source, f"holes[{i}]", "must be a hole id (text)")
        if v.tag != "tag:yaml.org,2002:str" and v.style is None and yaml.resolver.Resolver().resolve(
                yaml.ScalarNode, v.value, (True, False)) != "tag:yaml.org,2002:str":
            raise InputError(source, f"holes[{i}]", f"hole ids are text: write '{v.value}' in quotes")


def _mapping_get(node, key):
    if isinstance(node, yaml.MappingNode):
        for k, v in node.value:
            if k.value == key:
                return v
    return None
