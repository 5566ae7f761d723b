"""A run's stream of birds fed into the plant's slots (docs/plant.md "Slots").

The glue between the ticker's truth rows, :class:`rig.plant.slots.SlotFeeder` (which
bird is due, which slot is free) and ``birds.jsonl`` (:mod:`rig.records.birds`): the
runner hands every truth row to :meth:`StreamFeed.on_row`, which sets the plant inputs
that place the due birds and records each placement.
"""

from __future__ import annotations

from collections.abc import Mapping
from pathlib import Path

from rig.plan.plan import RunPlan
from rig.plant.fmi import Plant, Value
from rig.plant.slots import SlotFeeder
from rig.records.birds import BirdPlaced, BirdWriter


class StreamFeed:
    """Feeds ``plan``'s stream; :meth:`close` closes ``birds.jsonl``."""

    def __init__(self, plan: RunPlan, *, out: Path, origin_clock_s: float) -> None:
        assert plan.stream is not None
        objects = plan.scenario.plant.objects
        reference = None
        if objects:
            # the stream follows the last listed object: its first spacing counts from it
            x0 = [float(plan.plant_parameters[f"obj{k}_x0_m"]) for k in range(1, len(objects) + 1)]
            reference = min(x0)
        self.feeder = SlotFeeder(
            plan.stream.birds(),
            entry_m=plan.stream.entry_m,
            reference_front_m=reference,
            in_use=frozenset(range(1, len(objects) + 1)),
            count=plan.stream.spec.count,
            stand_at_m=plan.stream.stand_at_m,
        )
        self.origin_clock_s = origin_clock_s
        self.writer = BirdWriter(out)

    def on_row(self, row: Mapping[str, Value], plant: Plant) -> bool:
        """Place what is due after this row; True when plant inputs were set."""
        inputs, placed = self.feeder.on_row(row)
        if inputs:
            plant.set(inputs, allow={"input"})
        for p in placed:
            b = p.bird
            self.writer.write(
                BirdPlaced(
                    clock_s=float(row["rig_time_s"]) + self.origin_clock_s,
                    plant_time_s=p.plant_time_s,
                    bird=b.index,
                    slot=p.slot,
                    occupant=int(inputs[f"obj{p.slot}_place"]),
                    due_s=p.due_s,
                    x0_m=p.x0_m,
                    shape=b.shape,
                    length_m=b.length_m,
                    height_m=b.height_m,
                    mass_kg=b.mass_kg,
                    mu_s=b.mu_s,
                    mu_k=b.mu_k,
                    walk_speed_m_s=b.walk_speed_m_s,
                    walk_s=b.walk_s,
                )
            )
        if placed:
            self.writer.flush()
        return bool(inputs)

    def close(self) -> None:
        self.writer.close()
