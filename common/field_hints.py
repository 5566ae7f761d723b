""" "Did you mean" for a key a pydantic model forbids (``duraton_s`` -> ``duration_s``).

pydantic reports an unknown key as ``extra_forbidden`` with the key's location only;
the names the model would have taken are found here by walking the model's field types
along that location (through optional values, lists, tuples, mappings, and the tags that
pydantic puts into the location of a discriminated union's member), then offered with
:func:`difflib.get_close_matches`.

The controller keeps a copy of this in controller/config.py: it imports nothing of the
rest of the project (pyproject.toml's import contracts).
"""

from __future__ import annotations

import difflib
import types
import typing
from collections.abc import Mapping, Sequence
from typing import Any

from pydantic import BaseModel

__all__ = ["extra_key_hint", "field_names_at"]


def _members(annotation: Any) -> list[Any]:
    """The types an annotation may hold: Annotated and unions unwrapped."""
    origin = typing.get_origin(annotation)
    if origin is typing.Annotated:
        return _members(typing.get_args(annotation)[0])
    if origin is typing.Union or origin is types.UnionType:
        return [m for arg in typing.get_args(annotation) for m in _members(arg)]
    return [annotation]


def _is_model(candidate: Any) -> bool:
    return isinstance(candidate, type) and issubclass(candidate, BaseModel)


def _has_tag(model: type[BaseModel], tag: str) -> bool:
    """Whether ``tag`` is the Literal value of one of the model's fields (a discriminated
    union's member: pydantic puts the tag into the error's location)."""
    for field in model.model_fields.values():
        if typing.get_origin(field.annotation) is typing.Literal and tag in typing.get_args(
            field.annotation
        ):
            return True
    return False


def _step(candidate: Any, part: str | int) -> list[Any]:
    """The types one location part leads to from ``candidate``."""
    if _is_model(candidate):
        if isinstance(part, str) and part in candidate.model_fields:
            return _members(candidate.model_fields[part].annotation)
        if isinstance(part, str) and _has_tag(candidate, part):
            return [candidate]
        return []
    origin = typing.get_origin(candidate)
    args = [a for a in typing.get_args(candidate) if a is not Ellipsis]
    if isinstance(origin, type) and issubclass(origin, Mapping) and len(args) == 2:
        return _members(args[1])
    if isinstance(origin, type) and issubclass(origin, Sequence | frozenset | set):
        return [m for arg in args for m in _members(arg)] if isinstance(part, int) else []
    return []


def field_names_at(model: type[BaseModel], loc: Sequence[str | int]) -> list[str]:
    """The field names of the model(s) found at ``loc`` (pydantic's error location of
    the mapping that holds the key), sorted; empty when no model is there."""
    candidates: list[Any] = [model]
    for part in loc:
        candidates = [t for c in candidates for t in _step(c, part)]
    return sorted({name for c in candidates if _is_model(c) for name in c.model_fields})


def extra_key_hint(model: type[BaseModel], error: Mapping[str, Any]) -> str:
    """For an ``extra_forbidden`` error of ``model``: ``" (did you mean 'duration_s'?)"``,
    the model's closest field names; "" for any other error or when none is close."""
    loc = tuple(error.get("loc", ()))
    if error.get("type") != "extra_forbidden" or not loc or not isinstance(loc[-1], str):
        return ""
    close = difflib.get_close_matches(loc[-1], field_names_at(model, loc[:-1]), n=3)
    if not close:
        return ""
    return " (did you mean " + " or ".join(repr(name) for name in close) + "?)"
