"""The published JSON Schema of metrics.json (docs/metrics.schema.json), for the tests
that check every run's file against it (tests/rig, scenarios/)."""

from __future__ import annotations

import json
from functools import cache
from pathlib import Path
from typing import Any

from jsonschema import Draft202012Validator

METRICS_SCHEMA = Path(__file__).resolve().parents[1] / "docs" / "metrics.schema.json"


@cache
def metrics_validator() -> Draft202012Validator:
    schema = json.loads(METRICS_SCHEMA.read_text(encoding="utf-8"))
    Draft202012Validator.check_schema(schema)  # the schema itself is a valid one
    return Draft202012Validator(schema, format_checker=Draft202012Validator.FORMAT_CHECKER)


def validate_metrics(doc: Any) -> None:
    """Raises jsonschema.ValidationError when ``doc`` is not a valid metrics.json."""
    metrics_validator().validate(doc)
