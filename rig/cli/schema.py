"""`hilrig schema scenario|controller|station|campaign`: the JSON Schema of a YAML file kind.

The schemas are pydantic's ``model_json_schema`` of the models that validate those
files, so an editor (the YAML language server reads the ``# yaml-language-server:
$schema=`` line each shipped file starts with) completes and checks what the rig would
accept. The copies under docs/schemas/ are this command's output, committed; a test
holds them equal.
"""

from __future__ import annotations

import argparse
import json
from collections.abc import Callable
from typing import Any

from controller.config import ControllerConfig
from emulators.bl20.station import StationSpec
from rig.campaign.spec import campaign_file_schema
from rig.plan.scenario import scenario_file_schema

SCHEMAS: dict[str, Callable[[], dict[str, Any]]] = {
    "scenario": scenario_file_schema,
    "controller": ControllerConfig.model_json_schema,
    "station": StationSpec.model_json_schema,
    "campaign": campaign_file_schema,
}
"""File kind -> its schema; docs/schemas/<kind>.schema.json holds each."""

SCHEMA_DIALECT = "https://json-schema.org/draft/2020-12/schema"


def schema_of(kind: str) -> dict[str, Any]:
    """The JSON Schema of one file kind, as a dict (draft 2020-12, pydantic's dialect)."""
    return {"$schema": SCHEMA_DIALECT, **SCHEMAS[kind]()}


def schema_text(kind: str) -> str:
    """What the command prints and docs/schemas/<kind>.schema.json holds."""
    return json.dumps(schema_of(kind), indent=2, sort_keys=True) + "\n"


def register(subparsers: Any) -> None:
    parser = subparsers.add_parser(
        "schema",
        help="print the JSON Schema of a scenario, controller config, station or campaign file",
        description=__doc__,
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    parser.add_argument("kind", choices=sorted(SCHEMAS), help="which file kind")
    parser.set_defaults(func=print_schema)


def print_schema(args: argparse.Namespace) -> int:
    print(schema_text(args.kind), end="")
    return 0
