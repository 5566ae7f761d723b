"""A campaign file turned into its runs, every one compiled into a frozen RunPlan before
anything starts (as ``hilrig fat`` compiles a suite): a run that its axes make invalid is
refused with the campaign file's line, before the first run.

The runs, in this order (the same file always gives the same runs, which is what
``--resume`` relies on):

- every run of each base scenario (its variants included),
- x every fault case (kind x onset x duration),
- x every point of the sweep (the product of its axes),
- x every random sample.

With ``random.pick_scenario`` each sample draws its base scenario instead, and runs it
x fault cases x sweep. The random axes are drawn once per sample, in order, from one
generator seeded with ``random.seed``; every point of the sweep and every fault case of
a sample see the same draws (common random numbers: a sweep compares like with like).
"""

from __future__ import annotations

import copy
import glob
import hashlib
import itertools
import json
import re
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
from pydantic import ValidationError

from common.field_hints import extra_key_hint
from rig.campaign.spec import (
    RIG_KINDS,
    Campaign,
    RandomAxis,
    load_campaign,
)
from rig.plan.plan import (
    RunPlan,
    against_the_plan,
    compile_plan,
    controller_config,
    load_plans,
    overrides_of,
)
from rig.plan.scenario import Scenario, TimeMode
from rig.plan.yaml_source import Loc, YamlValidationError, dotted, error_path, line_of

SCENARIO_COLUMN = "scenario"
SAMPLE_COLUMN = "sample"
FAULT_COLUMNS = ("fault.kind", "fault.at_s", "fault.duration_s")
# how many problems of a bad campaign are listed before "... and N more"
MAX_PROBLEMS = 20


@dataclass(frozen=True, kw_only=True)
class CampaignRun:
    """One run of a campaign. ``run_id`` names its folder and its scenario; ``params``
    is what the campaign set (column -> value); ``judged`` the expectation kinds its
    metrics.json will hold (the rig's own included); ``digest`` the SHA-256 of its plan,
    so that ``--resume`` knows a finished run is this run."""

    index: int
    run_id: str
    base: str
    params: Mapping[str, Any]
    plan: RunPlan
    judged: frozenset[str]
    digest: str


@dataclass(frozen=True, kw_only=True)
class CompiledCampaign:
    campaign: Campaign
    path: Path
    runs: tuple[CampaignRun, ...]
    # the parameter columns, in order, and which are swept (the report plots against them)
    columns: tuple[str, ...]
    # the command line's --time, --seed and --samples it was compiled with (campaign.json
    # keeps them, so that `hilrig report` compiles the same runs again)
    options: Mapping[str, Any]

    @property
    def name(self) -> str:
        return self.campaign.name


class PathError(ValueError):
    """An axis path that the scenario's data does not have."""


_STEP = re.compile(r"([A-Za-z_]\w*)((?:\[[^\]]*\])*)")
_SELECTOR = re.compile(r"\[([^\]]*)\]")


def parse_path(path: str) -> list[str | int | slice]:
    """``plant.objects[1:].gap_m`` -> ``["plant", "objects", slice(1, None), "gap_m"]``."""
    steps: list[str | int | slice] = []
    for part in path.split("."):
        match = _STEP.fullmatch(part)
        if match is None:
            raise PathError(f"{path!r}: {part!r} is not a field name with [selectors]")
        steps.append(match.group(1))
        for selector in _SELECTOR.findall(match.group(2)):
            if selector == "*":
                steps.append(slice(None))
            elif ":" in selector:
                start, stop = selector.split(":", 1)
                steps.append(slice(int(start) if start else None, int(stop) if stop else None))
            else:
                steps.append(int(selector))
    return steps


def _number(value: Any) -> bool:
    return isinstance(value, int | float) and not isinstance(value, bool)


def assign(data: Any, path: str, *, op: str, value: Any) -> int:
    """Apply ``op`` (set, add, scale) with ``value`` at ``path`` in ``data`` (in place);
    returns how many places it changed. Raises PathError naming what is missing."""
    if op != "set" and not _number(value):
        raise PathError(f"{path}: {op} needs a number, not {value!r}")
    return _assign(data, parse_path(path), op=op, value=value, path=path, at="")


def _assign(
    node: Any, steps: Sequence[str | int | slice], *, op: str, value: Any, path: str, at: str
) -> int:
    step, rest = steps[0], steps[1:]
    if isinstance(step, str):
        if not isinstance(node, dict):
            raise PathError(f"{path}: {at or 'the scenario'} is not a mapping")
        here = f"{at}.{step}" if at else step
        if not rest:
            if op == "set":
                node[step] = copy.deepcopy(value)
                return 1
            current = node.get(step)
            if not _number(current):
                raise PathError(f"{path}: {here} is {current!r}, no number to {op}")
            node[step] = current + value if op == "add" else current * value
            return 1
        if step not in node or node[step] is None:
            if op != "set" or not isinstance(rest[0], str):
                raise PathError(f"{path}: the scenario has no {here}")
            node[step] = {}
        return _assign(node[step], rest, op=op, value=value, path=path, at=here)
    if not isinstance(node, list):
        raise PathError(f"{path}: {at} is not a list")
    if isinstance(step, int):
        if not -len(node) <= step < len(node):
            raise PathError(f"{path}: {at} has {len(node)} items, no [{step}]")
        chosen = [step]
    else:
        chosen = list(range(len(node)))[step]
        if not chosen:
            raise PathError(
                f"{path}: {at}[{step.start or ''}:{step.stop or ''}] selects no item of {len(node)}"
            )
    changed = 0
    for index in chosen:
        item_at = f"{at}[{index}]"
        if not rest:
            if op == "set":
                node[index] = copy.deepcopy(value)
            elif _number(node[index]):
                node[index] = node[index] + value if op == "add" else node[index] * value
            else:
                raise PathError(f"{path}: {item_at} is {node[index]!r}, no number to {op}")
            changed += 1
        else:
            changed += _assign(node[index], rest, op=op, value=value, path=path, at=item_at)
    return changed


def draw(axis: RandomAxis, rng: np.random.Generator) -> Any:
    """One draw of a random axis."""
    if axis.uniform is not None:
        return float(rng.uniform(axis.uniform.low, axis.uniform.high))
    if axis.normal is not None:
        return float(rng.normal(axis.normal.mean, axis.normal.std))
    if axis.integers is not None:
        return int(rng.integers(axis.integers.low, axis.integers.high + 1))
    assert axis.choice is not None
    return axis.choice[int(rng.integers(len(axis.choice)))]


def base_files(campaign: Campaign, *, path: Path, lines: dict[Loc, int]) -> list[Path]:
    """The scenario files the campaign names (globs expanded, sorted; ``_*.yaml``
    skipped in a glob, as ``hilrig fat`` skips them)."""
    files: list[Path] = []
    for index, pattern in enumerate(campaign.scenarios):
        full = path.parent / pattern
        if glob.has_magic(pattern):
            found = sorted(
                Path(p)
                for p in glob.glob(str(full), recursive=True)
                if not Path(p).name.startswith("_")
            )
        else:
            found = [full] if full.is_file() else []
        if not found:
            loc: Loc = ("scenarios", index)
            raise YamlValidationError(
                f"{path}:{line_of(lines, loc)}: {dotted(loc)}: no scenario file {full}"
            )
        files += [f.resolve() for f in found]
    return list(dict.fromkeys(files))


def plan_digest(plan: RunPlan) -> str:
    text = json.dumps(plan.to_json(), sort_keys=True, separators=(",", ":"))
    return hashlib.sha256(text.encode()).hexdigest()


@dataclass(frozen=True, kw_only=True)
class _Change:
    """One change the campaign makes to a run's scenario, and where the file says so."""

    loc: Loc
    fields: tuple[str, ...]
    op: str
    value: Any


def compile_campaign(
    path: Path,
    *,
    time: TimeMode | None = None,
    seed: int | None = None,
    samples: int | None = None,
) -> CompiledCampaign:
    """Every run of a campaign file, compiled. ``time``: the command line's ``--time``
    (wins over the campaign's and the scenarios'); ``seed`` and ``samples``: its
    ``--seed`` and ``--samples`` (replace ``random.seed`` and ``random.samples``).
    Raises YamlValidationError listing every problem as ``file:line: field: reason``."""
    path = Path(path)
    campaign, lines = load_campaign(path)
    if campaign.random is not None and (seed is not None or samples is not None):
        if samples is not None and samples < 1:
            raise YamlValidationError(f"--samples {samples}: at least 1")
        update = {"seed": seed, "samples": samples}
        campaign = campaign.model_copy(
            update={
                "random": campaign.random.model_copy(
                    update={k: v for k, v in update.items() if v is not None}
                )
            }
        )
    bases = [p for f in base_files(campaign, path=path, lines=lines) for p in load_plans(f)]
    mode = time or campaign.time
    cells = list(_cells(campaign, bases))
    if len(cells) > campaign.max_runs:
        raise YamlValidationError(
            f"{path}:{line_of(lines, ('max_runs',))}: the campaign plans {len(cells)} runs, "
            f"more than max_runs = {campaign.max_runs} (raise it if that is meant)"
        )
    runs: list[CampaignRun] = []
    problems: dict[str, list[str]] = {}
    for index, (base, params, changes) in enumerate(cells):
        run_id = f"{index:04d}_{base.name}"
        try:
            plan = _compile_run(base, changes, run_id=run_id, mode=mode)
        except _RunProblemsError as exc:
            for loc, why in exc.problems:
                message = f"{path}:{line_of(lines, loc)}: {dotted(loc)}: {why}"
                problems.setdefault(message, []).append(run_id)
            continue
        judged = frozenset(RIG_KINDS) | {e.kind for e in plan.scenario.expect}
        runs.append(
            CampaignRun(
                index=index,
                run_id=run_id,
                base=base.name,
                params=params,
                plan=plan,
                judged=judged,
                digest=plan_digest(plan),
            )
        )
    if problems:
        listed = [
            f"{message} (run {ids[0]}" + (f" and {len(ids) - 1} more)" if len(ids) > 1 else ")")
            for message, ids in problems.items()
        ]
        extra = len(listed) - MAX_PROBLEMS
        raise YamlValidationError(
            "\n".join(listed[:MAX_PROBLEMS] + ([f"... and {extra} more"] if extra > 0 else []))
        )
    if not runs:
        raise YamlValidationError(f"{path}: the campaign plans no run")
    _check_expectations(campaign, runs, path=path, lines=lines)
    return CompiledCampaign(
        campaign=campaign,
        path=path.resolve(),
        runs=tuple(runs),
        columns=_columns(campaign),
        options={"time": None if time is None else time.value, "seed": seed, "samples": samples},
    )


def _columns(campaign: Campaign) -> tuple[str, ...]:
    columns = [SCENARIO_COLUMN]
    if campaign.faults is not None:
        columns += FAULT_COLUMNS
    columns += [axis.column for axis in campaign.sweep]
    if campaign.random is not None:
        columns += [SAMPLE_COLUMN] + [axis.column for axis in campaign.random.axes]
    return tuple(columns)


def _cells(
    campaign: Campaign, bases: list[RunPlan]
) -> list[tuple[RunPlan, dict[str, Any], list[_Change]]]:
    """(base, params, changes) of every run, in the campaign's order."""
    fault_cases: list[tuple[dict[str, Any], list[_Change]]] = [({}, [])]
    if campaign.faults is not None:
        fa = campaign.faults
        fault_cases = []
        for (k, kind), at_s, duration_s in itertools.product(
            enumerate(fa.kinds), fa.onsets(), fa.duration_s
        ):
            fault = {**kind, "at_s": at_s}
            if duration_s is not None:
                fault["duration_s"] = duration_s
            params: dict[str, Any] = {
                "fault.kind": kind["kind"],
                "fault.at_s": at_s,
                "fault.duration_s": duration_s,
            }
            loc: Loc = ("faults", "kinds", k)
            op = "append" if fa.keep_scenario_faults else "replace"
            fault_cases.append((params, [_Change(loc=loc, fields=("faults",), op=op, value=fault)]))
    sweep_points: list[tuple[dict[str, Any], list[_Change]]] = []
    for point in itertools.product(*(axis.points() for axis in campaign.sweep)):
        params = {}
        changes = []
        for a, (axis, value) in enumerate(zip(campaign.sweep, point, strict=True)):
            params[axis.column] = value
            changes.append(_Change(loc=("sweep", a), fields=axis.fields, op=axis.op, value=value))
        sweep_points.append((params, changes))
    random = campaign.random
    out = []
    if random is None:
        for base in bases:
            for (fp, fc), (sp, sc) in itertools.product(fault_cases, sweep_points):
                out.append((base, {SCENARIO_COLUMN: base.name, **fp, **sp}, fc + sc))
        return out
    rng = np.random.default_rng(random.seed)
    samples = []
    for s in range(random.samples):
        picked = bases[int(rng.integers(len(bases)))] if random.pick_scenario else None
        params = {SAMPLE_COLUMN: s}
        changes = []
        for a, random_axis in enumerate(random.axes):
            value = draw(random_axis, rng)
            params[random_axis.column] = value
            changes.append(
                _Change(
                    loc=("random", "axes", a),
                    fields=random_axis.fields,
                    op=random_axis.op,
                    value=value,
                )
            )
        samples.append((picked, params, changes))
    if random.pick_scenario:
        for picked, rp, rc in samples:
            assert picked is not None
            for (fp, fc), (sp, sc) in itertools.product(fault_cases, sweep_points):
                out.append((picked, {SCENARIO_COLUMN: picked.name, **fp, **sp, **rp}, fc + sc + rc))
        return out
    for base in bases:
        for (fp, fc), (sp, sc) in itertools.product(fault_cases, sweep_points):
            for _, rp, rc in samples:
                out.append((base, {SCENARIO_COLUMN: base.name, **fp, **sp, **rp}, fc + sc + rc))
    return out


class _RunProblemsError(Exception):
    def __init__(self, problems: list[tuple[Loc, str]]) -> None:
        super().__init__(problems)
        self.problems = problems


def _compile_run(
    base: RunPlan, changes: list[_Change], *, run_id: str, mode: TimeMode | None
) -> RunPlan:
    """The base's scenario with the campaign's changes, compiled (raises
    _RunProblemsError with the campaign's location of each problem)."""
    data = base.scenario.model_dump(mode="json")
    for change in changes:
        try:
            if change.op == "replace":
                data["faults"] = [change.value]
            elif change.op == "append":
                data["faults"] = [*data.get("faults", []), change.value]
            else:
                for field in change.fields:
                    assign(data, field, op=change.op, value=change.value)
        except PathError as exc:
            raise _RunProblemsError([(change.loc, str(exc))]) from exc
    data["name"] = run_id
    if mode is not None:
        data["time"] = mode.value
    try:
        scenario = Scenario.model_validate(data)
    except ValidationError as exc:
        problems = []
        for error in exc.errors():
            loc = error_path(data, tuple(error["loc"]))
            problems.append(
                (
                    _blame(changes, loc),
                    f"{dotted(loc)}: {error['msg']}{extra_key_hint(Scenario, error)}",
                )
            )
        raise _RunProblemsError(problems) from exc
    try:
        controller = controller_config(overrides_of(scenario), source=base.scenario_path, lines={})
    except YamlValidationError as exc:
        raise _RunProblemsError([(_blame(changes, ("controller",)), str(exc))]) from exc
    plan = compile_plan(
        scenario,
        scenario_path=base.scenario_path,
        controller=controller,
        station_path=base.station_path,
    )
    problems = [
        (_blame(changes, loc), f"{dotted(loc)}: {why}") for loc, why in against_the_plan(plan)
    ]
    if plan.external_controller:
        # each run of a campaign starts the rig's own controller: an external one would
        # have to come up again for every run, by hand (docs/fat.md)
        problems.append(
            (
                _blame(changes, ("controller",)),
                "controller: external cannot run in a campaign (each run starts the rig's "
                "own controller); use hilrig run --controller external for a FAT",
            )
        )
    if problems:
        raise _RunProblemsError(problems)
    return plan


def _blame(changes: list[_Change], loc: Loc) -> Loc:
    """Where in the campaign file the change that reached ``loc`` is (the last change
    whose field is a prefix of it); the ``scenarios`` entry when none is."""
    text = dotted(loc)
    for change in reversed(changes):
        for field in change.fields:
            head = re.sub(r"\[[^\]]*\]", "", field)
            if re.sub(r"\[[^\]]*\]", "", text).startswith(head):
                return change.loc
    return ("scenarios",)


def _check_expectations(
    campaign: Campaign, runs: list[CampaignRun], *, path: Path, lines: dict[Loc, int]
) -> None:
    """Every aggregate expectation names an expectation that some run judges."""
    problems = []
    for index, expectation in enumerate(campaign.expect):
        kind = expectation.expectation
        if kind == "run":
            continue
        if not any(kind in r.judged for r in runs):
            loc: Loc = ("expect", index)
            known = sorted({k for r in runs for k in r.judged})
            problems.append(
                f"{path}:{line_of(lines, loc)}: {dotted(loc)}: no run of the campaign judges "
                f"{kind!r} (they judge: {', '.join(known)})"
            )
    if problems:
        raise YamlValidationError("\n".join(problems))
