"""The campaign file: base scenarios, the axes that vary them and the expectations over
all the runs. Reference: docs/campaigns.md.

A campaign file is validated like a scenario file (:mod:`rig.plan.yaml_source`): every
error names the file, the line and the field, and an unknown key the names it is closest
to. :func:`load_campaign` reads and validates it; :mod:`rig.campaign.expand` turns it into
the runs.
"""

from __future__ import annotations

from pathlib import Path
from typing import Annotated, Any, Literal, Self

from pydantic import Field, JsonValue, model_validator

from rig.faults.kinds import REGISTRY, NonNegative, StrictModel
from rig.plan.scenario import TimeMode
from rig.plan.yaml_source import Loc, load_yaml, validate

# A path into a scenario's fields: names joined by dots, each with list selectors:
# ``plant.objects[1].gap_m``, ``plant.objects[*].length_m``, ``plant.objects[1:].gap_m``,
# ``faults[0].at_s``, ``seed``.
PATH_PATTERN = (
    r"^[A-Za-z_]\w*(\[(\*|-?\d+|-?\d*:-?\d*)\])*(\.[A-Za-z_]\w*(\[(\*|-?\d+|-?\d*:-?\d*)\])*)*$"
)
# ``KIND.NAME``: a measurement of a run's metrics.json (an expectation kind, or the rig's
# own rig_real_time / run_complete, and one of its measurement names).
MEASUREMENT_PATTERN = r"^[a-z_][a-z0-9_]*\.[a-z_][a-z0-9_]*$"
# The rig's own judgements, in every run's metrics.json.
RIG_KINDS = ("rig_real_time", "run_complete")
# A guard against a typo in a range or a sample count that would plan a million runs.
DEFAULT_MAX_RUNS = 1000

FieldPath = Annotated[str, Field(pattern=PATH_PATTERN)]
Scalar = float | int | bool | str
Op = Literal["set", "add", "scale"]


class RangeSpec(StrictModel):
    """``start``, ``start + step``, ... up to ``stop`` (included when a step lands on it)."""

    start: float
    stop: float
    step: Annotated[float, Field(gt=0.0)]

    @model_validator(mode="after")
    def _ordered(self) -> Self:
        if self.stop < self.start:
            raise ValueError(f"stop = {self.stop} is before start = {self.start}")
        return self

    def values(self) -> tuple[float, ...]:
        # counted in steps, not by adding them up, so 0.1 steps do not drift off stop
        n = int((self.stop - self.start) / self.step + 1e-9) + 1
        return tuple(round(self.start + i * self.step, 12) for i in range(n))


class _Axis(StrictModel):
    """What every axis has: the scenario field(s) it sets (one path, or several that get
    the same value), how (``set`` the value, ``add`` it to the scenario's, ``scale`` the
    scenario's by it) and the name of its column (default: the path)."""

    field: FieldPath | tuple[FieldPath, ...]
    op: Op = "set"
    name: str | None = None

    @property
    def fields(self) -> tuple[str, ...]:
        return (self.field,) if isinstance(self.field, str) else self.field

    @property
    def column(self) -> str:
        return self.name or ",".join(self.fields)


class SweepAxis(_Axis):
    """A swept axis: every one of ``values`` (or of ``range``); the campaign runs the
    product of its sweep axes."""

    values: tuple[JsonValue, ...] | None = Field(default=None, min_length=1)
    range: RangeSpec | None = None

    @model_validator(mode="after")
    def _one_source(self) -> Self:
        if (self.values is None) == (self.range is None):
            raise ValueError("give exactly one of values and range")
        return self

    def points(self) -> tuple[Any, ...]:
        if self.values is not None:
            return self.values
        assert self.range is not None
        return self.range.values()


class Uniform(StrictModel):
    low: float
    high: float

    @model_validator(mode="after")
    def _ordered(self) -> Self:
        if self.high <= self.low:
            raise ValueError(f"high = {self.high} is not above low = {self.low}")
        return self


class Normal(StrictModel):
    mean: float
    std: Annotated[float, Field(gt=0.0)]


class Integers(StrictModel):
    """Whole numbers from ``low`` to ``high``, both included."""

    low: int
    high: int

    @model_validator(mode="after")
    def _ordered(self) -> Self:
        if self.high < self.low:
            raise ValueError(f"high = {self.high} is below low = {self.low}")
        return self


class RandomAxis(_Axis):
    """An axis drawn at random, once per sample, from one distribution."""

    uniform: Uniform | None = None
    normal: Normal | None = None
    integers: Integers | None = None
    choice: tuple[JsonValue, ...] | None = Field(default=None, min_length=1)

    @model_validator(mode="after")
    def _one_distribution(self) -> Self:
        given = [
            n for n in ("uniform", "normal", "integers", "choice") if getattr(self, n) is not None
        ]
        if len(given) != 1:
            raise ValueError(
                "give exactly one distribution of uniform, normal, integers and choice"
                + (f" (given: {', '.join(given)})" if given else "")
            )
        return self


class RandomSpec(StrictModel):
    """``samples`` draws of every random axis, from a generator seeded with ``seed``;
    with ``pick_scenario`` each sample also draws which base scenario it runs (otherwise
    every sample runs every base scenario)."""

    samples: int = Field(ge=1)
    seed: int = 0
    pick_scenario: bool = False
    axes: tuple[RandomAxis, ...] = ()


class FaultAxes(StrictModel):
    """Fault kinds x onsets x durations: each run gets one fault of one of ``kinds`` (its
    fields without ``at_s`` and ``duration_s``), starting at one of ``at_s`` and lasting
    one of ``duration_s`` (null: to the end of the run). It replaces the scenario's own
    faults unless ``keep_scenario_faults`` (then it is added after them)."""

    kinds: tuple[dict[str, JsonValue], ...] = Field(min_length=1)
    at_s: tuple[NonNegative, ...] | RangeSpec
    duration_s: tuple[Annotated[float, Field(gt=0.0)] | None, ...] = Field(
        default=(None,), min_length=1
    )
    keep_scenario_faults: bool = False

    @model_validator(mode="after")
    def _known_kinds(self) -> Self:
        for index, kind in enumerate(self.kinds):
            name = kind.get("kind")
            if name not in REGISTRY:
                raise ValueError(
                    f"kinds[{index}].kind: {name!r} is not a fault kind (known: "
                    f"{', '.join(sorted(REGISTRY))})"
                )
            for timing in ("at_s", "duration_s"):
                if timing in kind:
                    raise ValueError(f"kinds[{index}].{timing}: set by the axis, not the kind")
        return self

    def onsets(self) -> tuple[float, ...]:
        return self.at_s.values() if isinstance(self.at_s, RangeSpec) else self.at_s


class _Aggregate(StrictModel):
    why: str = ""  # the margin's reason, shown in the report


class EveryRun(_Aggregate):
    """A measurement within its limits in every run that asks for its expectation; a
    run that is missing, failed to run or did not measure it fails this."""

    kind: Literal["every_run"]
    measurement: Annotated[str, Field(pattern=MEASUREMENT_PATTERN)]
    min: float | None = None
    max: float | None = None

    @model_validator(mode="after")
    def _a_limit(self) -> Self:
        if self.min is None and self.max is None:
            raise ValueError("give min, max or both")
        return self

    @property
    def expectation(self) -> str:
        return self.measurement.split(".", 1)[0]


class PassRate(_Aggregate):
    """At least ``min_fraction`` of the runs that ask for ``expectation`` passed it
    (``run``: the run's whole verdict); a missing or failed run counts as not passed."""

    kind: Literal["pass_rate"]
    expectation: Annotated[str, Field(pattern=r"^[a-z_][a-z0-9_]*$")] = "run"
    min_fraction: Annotated[float, Field(gt=0.0, le=1.0)]


Aggregate = Annotated[EveryRun | PassRate, Field(discriminator="kind")]


class Campaign(StrictModel):
    name: str = Field(pattern=r"^[A-Za-z0-9_.-]+$")
    description: str = ""
    # scenario files or globs, relative to the campaign file; each of their runs (variants
    # included) is a base scenario
    scenarios: tuple[str, ...] = Field(min_length=1)
    # who keeps time in every run (the command line's --time wins); None: each scenario's
    time: TimeMode | None = None
    sweep: tuple[SweepAxis, ...] = ()
    random: RandomSpec | None = None
    faults: FaultAxes | None = None
    # judged over all the runs; none given: every run must pass
    expect: tuple[Aggregate, ...] = ()
    max_runs: int = Field(default=DEFAULT_MAX_RUNS, ge=1)


def load_campaign(path: Path) -> tuple[Campaign, dict[Loc, int]]:
    """Read and validate a campaign file; returns it with the line of every key. Raises
    YamlValidationError (``file:line: field: reason``)."""
    data, lines = load_yaml(Path(path))
    return validate(Campaign, data, source=Path(path), lines=lines), lines


def campaign_file_schema() -> dict[str, Any]:
    """The JSON Schema of a campaign file (docs/schemas/campaign.schema.json)."""
    return Campaign.model_json_schema()
