"""YAML files validated by pydantic, with errors that name the file, the line and the
field: ``scenario.yaml:14: plant.objects[2].mu_k: Input should be ...``, and an
unknown key the names it is closest to (``duraton_s: ... (did you mean 'duration_s'?)``).

The line of each key and list item is taken from the YAML parser's node marks, so an
error points at the line a person would edit.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any, TypeVar

import yaml
from pydantic import BaseModel, ValidationError

from common.errors import RigError
from common.field_hints import extra_key_hint
from controller.config import line_of, yaml_with_lines

__all__ = ["Loc", "YamlValidationError", "dotted", "error_path", "line_of", "load_yaml", "validate"]

Loc = tuple[str | int, ...]
ModelT = TypeVar("ModelT", bound=BaseModel)


class YamlValidationError(RigError):
    """A YAML file that cannot be read, parsed or validated; one line per problem."""


def dotted(loc: Loc) -> str:
    text = ""
    for part in loc:
        text += f"[{part}]" if isinstance(part, int) else (f".{part}" if text else str(part))
    return text or "(top level)"


def load_yaml(path: Path) -> tuple[Any, dict[Loc, int]]:
    """Parse ``path``; returns the data and the line of every key. Raises
    YamlValidationError naming the file and line of a syntax error."""
    try:
        text = Path(path).read_text(encoding="utf-8")
    except OSError as exc:
        raise YamlValidationError(f"{path}: cannot read: {exc.strerror}") from exc
    try:
        return yaml_with_lines(text)
    except yaml.YAMLError as exc:
        mark = getattr(exc, "problem_mark", None)
        line = mark.line + 1 if mark is not None else 1
        raise YamlValidationError(f"{path}:{line}: YAML syntax error: {exc}") from exc


def validate(model: type[ModelT], data: Any, *, source: Path, lines: dict[Loc, int]) -> ModelT:
    """Validate ``data`` against ``model``; raises YamlValidationError listing every
    problem as ``file:line: field: reason``."""
    try:
        return model.model_validate(data if data is not None else {})
    except ValidationError as exc:
        problems = []
        for error in exc.errors():
            loc = error_path(data, tuple(error["loc"]))
            hint = extra_key_hint(model, error)
            problems.append(f"{source}:{line_of(lines, loc)}: {dotted(loc)}: {error['msg']}{hint}")
        raise YamlValidationError("\n".join(problems)) from exc


def error_path(data: Any, loc: Loc) -> Loc:
    """The error location as a path into the data: pydantic inserts the tag of a
    discriminated union (``faults.0.wire_break.signal``), which is not in the file."""
    path: list[str | int] = []
    node = data
    for part in loc:
        if isinstance(node, dict) and part not in node and node.get("kind") == part:
            continue
        path.append(part)
        if isinstance(node, dict):
            node = node.get(part)
        elif isinstance(node, list) and isinstance(part, int) and part < len(node):
            node = node[part]
        else:
            node = None
    return tuple(path)
