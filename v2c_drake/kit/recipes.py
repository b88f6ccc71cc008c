"""Recipes: a network's training settings as a frozen dataclass, read from a YAML file in
``configs/`` by ``load_recipe`` (an unknown key or a wrong type is an InputError naming the file
and the field), overridden by command-line flags (``with_flags``), and recorded as a dict
(``recipe_dict``) with its sha256 (``recipe_sha256``) in every checkpoint and weights file.

Drake's ``yaml_load_typed``, which reads scenarios, cannot read recipes: it supports no tuple
fields (SegNet's widths, a recipe's stages: "the generic type tuple is not yet supported"), and it
builds a dataclass by setting fields on a default instance, so a frozen one refuses it and
``__post_init__``'s checks never run (it reads ``lr: -1.0`` as it is). ``load_recipe`` checks each
field against its type and makes the dataclass by its constructor, checks and all.
"""

from __future__ import annotations

import dataclasses
import hashlib
import json
import os
import pathlib
import re
import types
import typing

import yaml

from v2c_drake.errors import InputError

T = typing.TypeVar("T")


def load_recipe(path: str | os.PathLike, schema: type[T]) -> T:
    """The recipe file at ``path`` as a ``schema`` dataclass. Fields the file leaves out keep
    the dataclass's defaults; InputError naming the file and the field for an unknown key, a
    wrong type or a value the dataclass refuses."""
    path = pathlib.Path(path)
    if not path.is_file():
        raise InputError(f"{path}: no such recipe file")
    try:
        data = yaml.safe_load(path.read_text())
    except (yaml.YAMLError, UnicodeDecodeError) as e:
        raise InputError(f"{path}: not a YAML file ({' '.join(str(e).split())})") from None
    return _build(schema, {} if data is None else data, "", str(path))


def _build(tp, value, where: str, source: str):
    """``value`` (parsed YAML) checked against the type ``tp`` and built into it; ``where`` is
    the field's path in the file (``train.optimizer.lr``, ``stages[1].name``)."""
    def fail(expected: str):
        raise InputError(f"{source}: {where or 'the file'}: expected {expected}, got {value!r}")

    origin, args = typing.get_origin(tp), typing.get_args(tp)
    if origin in (typing.Union, types.UnionType):  # X | None, the only union recipes use
        if value is None:
            return None
        (inner,) = [a for a in args if a is not type(None)]
        return _build(inner, value, where, source)
    if dataclasses.is_dataclass(tp):
        if not isinstance(value, dict):
            fail(f"a mapping of {tp.__name__}'s fields")
        hints = typing.get_type_hints(tp)
        names = [f.name for f in dataclasses.fields(tp) if f.init]
        for key in value:
            if key not in names:
                raise InputError(f"{source}: {field_path(where, key)}: unknown field; allowed: {', '.join(names)}")
        kwargs = {k: _build(hints[k], v, field_path(where, k), source) for k, v in value.items()}
        try:
            return tp(**kwargs)
        except (ValueError, TypeError) as e:  # the dataclass's own checks (__post_init__)
            raise InputError(f"{source}: {where or 'the file'}: {' '.join(str(e).split())}") from None
    if origin in (tuple, list):
        if not isinstance(value, list):
            fail("a list")
        if origin is tuple and args[-1] is not Ellipsis:
            if len(value) != len(args):
                fail(f"a list of {len(args)}")
            items = [_build(a, v, f"{where}[{i}]", source) for i, (a, v) in enumerate(zip(args, value))]
        else:
            items = [_build(args[0], v, f"{where}[{i}]", source) for i, v in enumerate(value)]
        return tuple(items) if origin is tuple else items
    if tp is bool:
        if not isinstance(value, bool):
            fail("true or false")
        return value
    if tp is int:
        if isinstance(value, bool) or not isinstance(value, int):
            fail("an integer")
        return value
    if tp is float:
        if isinstance(value, str) and re.fullmatch(r"[-+]?\d+(\.\d*)?[eE][-+]?\d+", value):
            fail(f"a number (YAML reads {value} as text: write it with a decimal point, as 1.0e-3)")
        if isinstance(value, bool) or not isinstance(value, (int, float)):
            fail("a number")
        return float(value)
    if tp is str:
        if not isinstance(value, str):
            fail("a string")
        return value
    raise TypeError(f"recipe field type {tp!r} is not supported")


def with_flags(recipe: T, **flags) -> T:
    """``recipe`` with each flag given (not None) in place of the field of its name: command-line
    flags over a recipe file."""
    return dataclasses.replace(recipe, **{k: v for k, v in flags.items() if v is not None})


def field_path(where: str, key: str) -> str:
    return f"{where}.{key}" if where else key


def recipe_dict(recipe) -> dict:
    """A recipe dataclass as plain data (dicts, lists, numbers, strings, None)."""
    return plain(dataclasses.asdict(recipe))


def recipe_sha256(recipe: dict | None) -> str | None:
    """The sha256 (hex) of a ``recipe_dict``'s canonical JSON (sorted keys, no spaces)."""
    if recipe is None:
        return None
    return hashlib.sha256(json.dumps(recipe, sort_keys=True, separators=(",", ":")).encode()).hexdigest()


def plain(x):
    """Tuples -> lists, recursively, so data compares equal after a save/load round trip."""
    if isinstance(x, dict):
        return {k: plain(v) for k, v in x.items()}
    if isinstance(x, (list, tuple)):
        return [plain(v) for v in x]
    return x

