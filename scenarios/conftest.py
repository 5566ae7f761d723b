"""Each scenario file here is a pytest test (one per variant), its expectations the
assertions: `pytest scenarios/` runs the shipped suite. Run folders with the report of
each go to out/scenarios/<time>/<name> (``--scenario-out`` to change).

``--scenario-time`` picks who keeps time (docs/virtual-time.md):

- ``ci`` (the default): every scenario in virtual time (deterministic verdicts, no
  margins for a loaded machine), except those whose file says ``time: real``
  (``real_time/``: Example 3 with the margins of real time on this kind of host), which
  run in real time only; and :data:`REAL_TIME_SUBSET` in real time as well. They guard
  the real-time path; real-time runs need a core each for the rig and the controller,
  so run them one at a time (``-p no:xdist``, as ci/check does: they carry the
  ``realtime`` marker; the virtual-time runs, whose results no neighbour moves, run
  two at a time there);
- ``virtual`` or ``real``: every scenario in that mode.

The test ids carry the mode: ``example3_singulation[virtual]``."""

from __future__ import annotations

import json
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import pytest

from rig.cli.execute import Outcome, execute, format_table
from rig.plan.plan import RunPlan, load_plans
from rig.plan.scenario import TimeMode
from tests.schemas import validate_metrics

REAL_TIME_SUBSET = frozenset({"can_silence", "modbus_delay"})
"""Run in real time too by default: a CAN fault and a Modbus fault (their timeouts on the
wall clock), beside real_time/example3_real_time.yaml."""


def pytest_addoption(parser: pytest.Parser) -> None:
    parser.addoption(
        "--scenario-out",
        default="out/scenarios",
        help="folder for the scenario runs' files (default out/scenarios)",
    )
    parser.addoption(
        "--scenario-max-s",
        default=str(MAX_SUITE_DURATION_S),
        help="deselect scenarios longer than this many plant seconds (default 600: the "
        "hour's soak is for bench/soak.py or hilrig run)",
    )
    parser.addoption(
        "--scenario-time",
        choices=("ci", "virtual", "real"),
        default="ci",
        help="ci: all in virtual time plus a real-time subset (default); or all in one mode",
    )


# Longer scenarios (the hour's soak, soak/stream_1h.yaml) are not run by the suite:
# they are deselected (pytest counts them so) unless --scenario-max-s says otherwise.
MAX_SUITE_DURATION_S = 600.0


def pytest_collection_modifyitems(config: pytest.Config, items: list[pytest.Item]) -> None:
    limit = float(config.getoption("--scenario-max-s"))
    long = [i for i in items if isinstance(i, ScenarioItem) and i.plan.scenario.duration_s > limit]
    if long:
        config.hook.pytest_deselected(items=long)
        items[:] = [i for i in items if i not in long]


def pytest_collect_file(parent: pytest.Collector, file_path: Path) -> pytest.Collector | None:
    if file_path.suffix == ".yaml" and not file_path.name.startswith("_"):
        return ScenarioFile.from_parent(parent, path=file_path)
    return None


class ScenarioFile(pytest.File):
    def collect(self) -> Iterator[pytest.Item]:
        choice = self.config.getoption("--scenario-time")
        for plan in load_plans(self.path):
            modes = {
                "virtual": [TimeMode.VIRTUAL],
                "real": [TimeMode.REAL],
                "ci": [plan.time]
                if "time" in plan.scenario.model_fields_set  # the file says who keeps time
                else [TimeMode.VIRTUAL]
                + ([TimeMode.REAL] if plan.name in REAL_TIME_SUBSET else []),
            }[choice]
            for mode in modes:
                item = ScenarioItem.from_parent(
                    self, name=f"{plan.name}[{mode.value}]", plan=plan.with_time(mode)
                )
                if mode is TimeMode.REAL:
                    # judged on the wall clock: ci/check runs these one at a time, and
                    # the virtual-time ones (deterministic, whatever runs beside them)
                    # two at a time
                    item.add_marker(pytest.mark.realtime)
                yield item


class ScenarioFailedError(AssertionError):
    """One or more expectations of a scenario run failed."""


class ScenarioItem(pytest.Item):
    def __init__(self, *, plan: RunPlan, **kwargs: Any) -> None:
        super().__init__(**kwargs)
        self.plan = plan
        self.outcome: Outcome | None = None

    def runtest(self) -> None:
        out = Path(self.config.getoption("--scenario-out")) / self.plan.time.value / self.plan.name
        self.outcome = execute(self.plan, out=out, progress=False)
        if (out / "metrics.json").is_file():  # every run's file fits the published schema
            validate_metrics(json.loads((out / "metrics.json").read_text(encoding="utf-8")))
        if not self.outcome.passed:
            raise ScenarioFailedError(format_table(self.outcome))

    def repr_failure(self, excinfo: pytest.ExceptionInfo[BaseException], style: Any = None) -> str:
        if isinstance(excinfo.value, ScenarioFailedError):
            return f"{excinfo.value}\nfiles: {self.outcome.out if self.outcome else '?'}"
        return str(super().repr_failure(excinfo))

    def reportinfo(self) -> tuple[Path, int, str]:
        return self.path, 0, f"scenario {self.plan.name}"
