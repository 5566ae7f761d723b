"""The production controller with one deliberate fault (a "mutant"): nearly right, wrong
in one way a judge must see.

The rig's tests run it in place of the production controller to show that each
expectation fails a controller that does that one thing wrong (docs/scenarios.md,
"Wrong controllers"). A mutant patches the production controller's own classes in this
process only, then runs :func:`controller.main.main` unchanged, so it speaks to the rig
exactly as the real one does, in either time mode.

``python -m tests.rig.mutant_controller MUTANT --config CONTROLLER.yaml``
"""

from __future__ import annotations

import sys
from collections.abc import Callable
from dataclasses import replace
from typing import Any

from controller import main as controller_main
from controller.core import Commands, ControllerCore, PollInputs
from controller.runtime import ControllerRuntime


def _patch_step(change: Callable[[ControllerCore, PollInputs, Commands], Commands]) -> None:
    """Every poll's commands go through ``change`` (the core, the poll, its commands)."""
    step = ControllerCore.step

    def mutated(self: ControllerCore, inputs: PollInputs) -> Commands:
        return change(self, inputs, step(self, inputs))

    ControllerCore.step = mutated  # type: ignore[method-assign]


def _blink(*, bit: Callable[[ControllerCore], int], period_s: float) -> None:
    """An output bit lit every other ``period_s`` whatever the controller reads, besides
    when the core sets it."""

    def change(core: ControllerCore, inputs: PollInputs, cmd: Commands) -> Commands:
        if int(inputs.now_s / period_s) % 2 == 0:
            return cmd
        return replace(cmd, output_word=cmd.output_word | 1 << bit(core))

    _patch_step(change)


def lamp_only() -> None:
    """The safe state shows only as the lamp: the conveyors keep their line speeds
    and stay enabled."""

    def change(core: ControllerCore, _: PollInputs, cmd: Commands) -> Commands:
        if not cmd.safe_state:
            return cmd
        sing = core.config.singulation
        return replace(
            cmd,
            c1_speed_m_s=sing.c1_speed_m_s,
            c2_speed_m_s=sing.c2_speed_m_s,
            echo_drives=frozenset(),
        )

    _patch_step(change)


def stops_c1_only() -> None:
    """The safe state stops C1 and lights the lamp; C2 runs on at its line speed."""

    def change(core: ControllerCore, _: PollInputs, cmd: Commands) -> Commands:
        if not cmd.safe_state:
            return cmd
        return replace(
            cmd,
            c2_speed_m_s=core.config.singulation.c2_speed_m_s,
            echo_drives=cmd.echo_drives - {"c2"},
        )

    _patch_step(change)


def _stopped_after_first_safe_state(*speeds: str) -> None:
    """From the first safe state on, the conveyors whose commands are ``speeds``
    (``c1_speed_m_s``, ``c2_speed_m_s``) stay stopped for the rest of the run; the
    lamp and the rest follow the core."""
    stopped = False

    def change(core: ControllerCore, _: PollInputs, cmd: Commands) -> Commands:
        nonlocal stopped
        stopped = stopped or cmd.safe_state
        return replace(cmd, **dict.fromkeys(speeds, 0.0)) if stopped else cmd

    _patch_step(change)


def never_restarts() -> None:
    """After its first safe state the lamp follows the faults as it should, but the
    conveyors stay stopped for the rest of the run."""
    _stopped_after_first_safe_state("c1_speed_m_s", "c2_speed_m_s")


def restarts_c1_only() -> None:
    """Recovers from its first safe state with C1 only: C2 stays stopped."""
    _stopped_after_first_safe_state("c2_speed_m_s")


def late_trigger() -> None:
    """Every trigger is sent 20 ms after the instant the controller planned for it."""
    fire = ControllerRuntime._fire

    def mutated(self: ControllerRuntime, trigger: Any, *, now_s: float) -> bool:
        late = replace(trigger, fire_at_s=trigger.fire_at_s + 0.020)
        return fire(self, late, now_s=now_s)

    ControllerRuntime._fire = mutated  # type: ignore[method-assign]


def double_trigger() -> None:
    """Every trigger is sent twice, the second 60 ms after the first (a bounce)."""
    fire = ControllerRuntime._fire

    def mutated(self: ControllerRuntime, trigger: Any, *, now_s: float) -> bool:
        if not fire(self, trigger, now_s=now_s):
            return False
        return fire(self, replace(trigger, fire_at_s=trigger.fire_at_s + 0.060), now_s=now_s)

    ControllerRuntime._fire = mutated  # type: ignore[method-assign]


def _at_line_speed(speed: str) -> None:
    """The conveyor whose command is ``speed`` (``c1_speed_m_s`` or ``c2_speed_m_s``,
    a field of both the commands and the singulation config) runs at its line speed
    whenever it runs at all."""

    def change(core: ControllerCore, _: PollInputs, cmd: Commands) -> Commands:
        if cmd.safe_state or getattr(cmd, speed) == 0.0:
            return cmd
        return replace(cmd, **{speed: getattr(core.config.singulation, speed)})

    _patch_step(change)


def constant_c1() -> None:
    """C1 runs at its line speed whatever the spacing: no cycle control (law 14 off)."""
    _at_line_speed("c1_speed_m_s")


def constant_c2() -> None:
    """C2 runs at its line speed whatever the pitch: no pitch control on C2."""
    _at_line_speed("c2_speed_m_s")


def slow_slip_alarm() -> None:
    """do0 follows the slip alarm 0.3 s late: it is lit from 0.3 s after the core
    first set it, for as long as the core holds it then."""
    since_s: float | None = None

    def change(core: ControllerCore, inputs: PollInputs, cmd: Commands) -> Commands:
        nonlocal since_s
        bit = 1 << core.config.station.slip_alarm_bit
        if not cmd.output_word & bit:
            since_s = None
            return cmd
        since_s = inputs.now_s if since_s is None else since_s
        if inputs.now_s - since_s < 0.3:
            return replace(cmd, output_word=cmd.output_word & ~bit)
        return cmd

    _patch_step(change)


def blinking_slip_alarm() -> None:
    """Lights the slip alarm every other 0.1 s whatever it reads, besides when the core
    sets it: it meets every slip within 0.1 s without detecting any."""
    _blink(bit=lambda core: core.config.station.slip_alarm_bit, period_s=0.1)


def blinking_sensor_fault() -> None:
    """Lights the sensor-fault output every other half second whatever it reads,
    besides when the core raises it."""
    _blink(bit=lambda core: core.config.station.sensor_fault_bit, period_s=0.5)


def early_release() -> None:
    """Holds its safe state for 0.3 s, then clears the lamp and runs the line again
    while the cause is still there (for as long as the core would have held it)."""
    since_s: float | None = None

    def change(core: ControllerCore, inputs: PollInputs, cmd: Commands) -> Commands:
        nonlocal since_s
        if not cmd.safe_state:
            since_s = None
            return cmd
        since_s = inputs.now_s if since_s is None else since_s
        if inputs.now_s - since_s < 0.3:
            return cmd
        sing, station = core.config.singulation, core.config.station
        lamp = 0 if station.safe_state_bit is None else 1 << station.safe_state_bit
        return replace(
            cmd,
            c1_speed_m_s=sing.c1_speed_m_s,
            c2_speed_m_s=sing.c2_speed_m_s,
            output_word=cmd.output_word & ~lamp,
            safe_state=False,
            echo_drives=frozenset(),
        )

    _patch_step(change)


MUTANTS: dict[str, Callable[[], None]] = {
    f.__name__: f
    for f in (
        lamp_only,
        stops_c1_only,
        never_restarts,
        restarts_c1_only,
        late_trigger,
        double_trigger,
        constant_c1,
        constant_c2,
        slow_slip_alarm,
        early_release,
        blinking_sensor_fault,
        blinking_slip_alarm,
    )
}


def main(argv: list[str]) -> int:
    if not argv or argv[0] not in MUTANTS:
        print(f"usage: mutant_controller {{{','.join(MUTANTS)}}} --config FILE", file=sys.stderr)
        return 2
    MUTANTS[argv[0]]()
    return controller_main.main(argv[1:])


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
