"""A scenario's stream of birds (``plant.stream``): an arrival process, seeded.

Besides (or after) its listed ``objects``, a scenario may describe a stream: the birds'
front-to-front spacing on the belt (or their interval in time), their size, mass and
friction as distributions, and the share of walkers. The birds are drawn lazily, one at
a time, each attribute from its own random generator seeded from the scenario's seed
(or the stream's own), so bird i is the same bird whatever happened before it and
however long the run: a stream is reproducible for a seed. The plant takes them through
its slots (:mod:`rig.plant.slots`); docs/scenarios.md ("Streams") is the reference.
"""

from __future__ import annotations

from collections.abc import Iterator
from dataclasses import dataclass
from typing import Annotated, Literal, Self

import numpy as np
from pydantic import Field, model_validator

from controller.config import ControllerConfig
from controller.core import c1_decel_m_s2, sighting_delay_s
from controller.singulation import blind_speed_m_s, observable_envelope, spacing_envelope
from fmu.variables import SHAPES
from rig.faults.kinds import NonNegative, Positive, StrictModel
from rig.plant.slots import Bird

# attempts of a truncated normal draw before the bounds are taken as they are
_REDRAWS = 100
# By default a bird enters this far upstream of the first line array: belt on which a
# walker can walk before the sensors see it
ENTRY_UPSTREAM_M = 0.5
# A walker that may not walk in sight stands once its front is this close to the first
# array (a tick's travel at the belt's top speed, with margin)
STAND_BEFORE_SIGHT_M = 0.02


class Fixed(StrictModel):
    """Always ``value``."""

    dist: Literal["fixed"]
    value: float


class Uniform(StrictModel):
    """Uniform on [low, high]."""

    dist: Literal["uniform"]
    low: float
    high: float

    @model_validator(mode="after")
    def _ordered(self) -> Self:
        if self.high < self.low:
            raise ValueError(f"high = {self.high} is below low = {self.low}")
        return self


class Normal(StrictModel):
    """Normal, truncated to [low, high] (drawn again until inside)."""

    dist: Literal["normal"]
    mean: float
    std: NonNegative
    low: float
    high: float

    @model_validator(mode="after")
    def _ordered(self) -> Self:
        if self.high < self.low:
            raise ValueError(f"high = {self.high} is below low = {self.low}")
        if not self.low <= self.mean <= self.high:
            raise ValueError(f"mean = {self.mean} lies outside [low, high]")
        return self


class Envelope(StrictModel):
    """Spacing only: uniform over the controller's observable envelope at its t_c (the
    envelope from the cap, docs/controller.md "Holding the cycle"), each end pulled in
    by ``margin`` of its width."""

    dist: Literal["envelope"]
    margin: Annotated[float, Field(ge=0.0, lt=0.5)] = 0.05


Dist = Annotated[Fixed | Uniform | Normal, Field(discriminator="dist")]
SpacingDist = Annotated[Fixed | Uniform | Normal | Envelope, Field(discriminator="dist")]


def _fixed(value: float) -> Fixed:
    return Fixed(dist="fixed", value=value)


class StreamSpec(StrictModel):
    """The arrival process. Exactly one of ``spacing_m`` (front to front on the belt:
    the birds ride C1 and arrive as fast as the belt brings them) and ``interval_s`` /
    ``rate_per_min`` (an infeed of its own pace: bird after bird in time)."""

    # birds in the stream (None: as many as the run takes)
    count: Annotated[int, Field(ge=1)] | None = None
    spacing_m: SpacingDist | None = None
    interval_s: Dist | None = None
    rate_per_min: Positive | None = None
    shape: Literal["box", "triangle", "broiler"] = "broiler"
    length_m: Dist = _fixed(0.25)
    height_m: Dist = _fixed(0.20)
    mass_kg: Dist = _fixed(2.0)
    mu_s: Dist = _fixed(0.6)
    # drawn, then held at mu_s if above it (kinetic friction never exceeds static)
    mu_k: Dist = _fixed(0.5)
    # share of the birds that walk: each walks at a drawn speed relative to the belt
    # for a drawn time after it enters, then stands
    walkers: Annotated[float, Field(ge=0.0, le=1.0)] = 0.0
    walk_speed_m_s: Dist = Uniform(dist="uniform", low=-0.05, high=0.10)
    walk_s: Dist = Uniform(dist="uniform", low=0.3, high=1.0)
    # False: a walker stands before it comes into sight of the first line array (it
    # walks on the belt upstream of the sensors only)
    walk_in_sight: bool = True
    # where a bird's front enters (None: ENTRY_UPSTREAM_M upstream of the first array)
    entry_m: float | None = None
    # the stream's own seed (None: the scenario's)
    seed: int | None = None

    @model_validator(mode="after")
    def _one_arrival_process(self) -> Self:
        given = [n for n in ("spacing_m", "interval_s", "rate_per_min") if getattr(self, n)]
        if len(given) != 1:
            raise ValueError(
                "give exactly one of spacing_m (on the belt), interval_s or rate_per_min "
                f"(in time); got {given or 'none'}"
            )
        for name in ("length_m", "height_m"):
            if _low(getattr(self, name)) <= 0.0:
                raise ValueError(f"{name} must be > 0 everywhere (its lowest value is not)")
        for name in ("mass_kg", "mu_s", "mu_k", "walk_s"):
            if _low(getattr(self, name)) < 0.0:
                raise ValueError(f"{name} must be >= 0 everywhere (its lowest value is not)")
        if self.interval_s is not None and _low(self.interval_s) <= 0.0:
            raise ValueError("interval_s must be > 0 everywhere (its lowest value is not)")
        if self.spacing_m is not None and not isinstance(self.spacing_m, Envelope):
            shortest, longest = _low(self.spacing_m), _high(self.length_m)
            if shortest <= longest:
                raise ValueError(
                    f"spacing_m's lowest value {shortest} m does not exceed the longest bird "
                    f"({longest} m): birds would overlap"
                )
        return self


def _low(d: Fixed | Uniform | Normal) -> float:
    return d.value if isinstance(d, Fixed) else d.low


def _high(d: Fixed | Uniform | Normal) -> float:
    return d.value if isinstance(d, Fixed) else d.high


def envelope_m(config: ControllerConfig) -> tuple[float, float]:
    """The observable envelope (d_min, d_max) at the controller's t_c from the cap:
    the figures bench/singulation.py draws and docs/controller.md tabulates."""
    sing = config.singulation
    sighting = sing.e_d_m - config.sensors.lav.x_m
    delay = sighting_delay_s(config)
    decel = c1_decel_m_s2(config)
    e15 = spacing_envelope(
        cycle_s=sing.cycle_s,
        tau_s=sing.tau_s,
        mu=sing.mu,
        v_min_m_s=sing.v_min_m_s,
        v_max_m_s=sing.v_max_m_s,
    )
    cap = blind_speed_m_s(
        elapsed_s=0.0,
        cycle_s=sing.cycle_s,
        sighting_m=sighting,
        tau_s=sing.tau_s,
        decel_m_s2=decel,
        v_min_m_s=sing.v_min_m_s,
        v_max_m_s=sing.v_max_m_s,
        sighting_delay_s=delay,
    )
    at_cap = observable_envelope(
        cycle_s=sing.cycle_s,
        sighting_m=sighting,
        tau_s=sing.tau_s,
        accel_m_s2=config.can.profile_accel_m_s2,
        decel_m_s2=decel,
        v_min_m_s=sing.v_min_m_s,
        v_max_m_s=sing.v_max_m_s,
        sighting_delay_s=delay,
        start_speed_m_s=sing.v_max_m_s if cap is None else cap,
    )
    return max(e15.d_min_m, at_cap.d_min_m), min(e15.d_max_m, at_cap.d_max_m)


@dataclass(frozen=True, kw_only=True)
class ResolvedStream:
    """A stream with every number known (the envelope computed for the controller),
    as the run and the evaluation use it."""

    spec: StreamSpec
    seed: int
    entry_m: float
    spacing: Fixed | Uniform | Normal | None  # None: in time
    stand_at_m: float | None = None  # a walker stands once its front reaches this

    @property
    def interval(self) -> Fixed | Uniform | Normal | None:
        if self.spec.rate_per_min is not None:
            return _fixed(60.0 / self.spec.rate_per_min)
        return self.spec.interval_s

    def birds(self) -> Iterator[Bird]:
        """The stream's birds in order (endless unless ``count`` is set)."""
        return draw_birds(self)


def resolve_stream(
    spec: StreamSpec, *, seed: int, config: ControllerConfig, first_array_m: float
) -> ResolvedStream:
    spacing: Fixed | Uniform | Normal | None
    if isinstance(spec.spacing_m, Envelope):
        d_min, d_max = envelope_m(config)
        pull = spec.spacing_m.margin * (d_max - d_min)
        spacing = Uniform(dist="uniform", low=d_min + pull, high=d_max - pull)
    else:
        spacing = spec.spacing_m
    entry_m = spec.entry_m if spec.entry_m is not None else first_array_m - ENTRY_UPSTREAM_M
    return ResolvedStream(
        spec=spec,
        seed=spec.seed if spec.seed is not None else seed,
        entry_m=entry_m,
        spacing=spacing,
        stand_at_m=None if spec.walk_in_sight else first_array_m - STAND_BEFORE_SIGHT_M,
    )


_ATTRIBUTES = ("spacing", "length", "height", "mass", "mu_s", "mu_k", "walker", "speed", "walk")


def draw_birds(stream: ResolvedStream) -> Iterator[Bird]:
    """Bird after bird; each attribute has its own generator, seeded by (seed, its
    number), so one attribute's draws never shift another's."""
    spec = stream.spec
    rng = {name: np.random.default_rng([stream.seed, 15, i]) for i, name in enumerate(_ATTRIBUTES)}
    index = 0
    while spec.count is None or index < spec.count:
        index += 1
        length = _draw(spec.length_m, rng["length"])
        mu_s = _draw(spec.mu_s, rng["mu_s"])
        walker = bool(rng["walker"].random() < spec.walkers)
        speed = _draw(spec.walk_speed_m_s, rng["speed"])
        walk_s = _draw(spec.walk_s, rng["walk"])
        apart = stream.spacing if stream.spacing is not None else stream.interval
        assert apart is not None
        gap = _draw(apart, rng["spacing"])
        yield Bird(
            index=index,
            shape=SHAPES[spec.shape],
            length_m=length,
            height_m=_draw(spec.height_m, rng["height"]),
            mass_kg=_draw(spec.mass_kg, rng["mass"]),
            mu_s=mu_s,
            mu_k=min(_draw(spec.mu_k, rng["mu_k"]), mu_s),
            spacing_m=gap if stream.spacing is not None else None,
            interval_s=gap if stream.spacing is None else None,
            walk_speed_m_s=speed if walker else 0.0,
            walk_s=walk_s if walker else 0.0,
        )


def _draw(d: Fixed | Uniform | Normal, rng: np.random.Generator) -> float:
    if isinstance(d, Fixed):
        return float(d.value)
    if isinstance(d, Uniform):
        return float(rng.uniform(d.low, d.high))
    for _ in range(_REDRAWS):
        value = float(rng.normal(d.mean, d.std))
        if d.low <= value <= d.high:
            return value
    return float(min(max(d.mean, d.low), d.high))
