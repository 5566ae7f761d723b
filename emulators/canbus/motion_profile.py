"""The drive's motion profile: velocity ramp, profile position, following-error supervision.

Pure: no canopen, no bus, no clock read. The drive node (:mod:`emulators.canbus.cia402_drive`)
hands it the elapsed time (``dt_s``), the instant (``now_s``, s on the rig's clock) and the
measured position, and asks it what to command (:meth:`MotionProfile.velocity_command`).
Units are the drive's own (docs/hardware.md "Drives on CAN"; the EDS files): mm/s, mm/s^2
and um for the conveyors (profile velocity, 0x6060 = 3), mrad/s, mrad/s^2 and mrad for
the singulator (profile position, 0x6060 = 1).

- Profile velocity (CiA 402-2 section 12): the velocity demand ramps towards 0x60FF,
  limited to 0x607F, with 0x6083 while speeding up and 0x6084 while slowing down or
  reversing; controlword bit 8 (halt) ramps to 0.
- Profile position (CiA 402-2 section 11): a velocity-limited (0x6081, 0x607F) and
  acceleration-limited approach to the set-point, braking with 0x6084 in time to stop on
  it; a set-point is taken on the rising edge of controlword bit 4, relative to the last
  target with bit 6. Following error (0x60F4) is demand minus actual position; outside
  the window 0x6065 for longer than 0x6066 it is a trip (EMCY 0x8611, the node's job).
- Quick stop and fault reaction: the demand ramps to 0 with 0x6085.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from emulators.canbus.cia402_state_machine import (
    SW_OP_MODE_12,
    SW_OP_MODE_13,
    SW_TARGET_REACHED,
    DriveError,
)

MODE_PROFILE_POSITION = 1
MODE_PROFILE_VELOCITY = 3

# Windows in drive units: target reached within 10 mm/s (conveyor) or 10 mrad
# (singulator); "speed zero" below 5 units/s. Fixed here; the EDS has no 0x606D/0x6067.
VELOCITY_WINDOW = 10
POSITION_WINDOW = 10
ZERO_SPEED_THRESHOLD = 5
# Singulator position loop gain, 1/s: with the built-in plant's 20 ms lag the loop
# tau*s^2 + s + k is overdamped (zeta = 1/(2*sqrt(0.02*10)) = 1.1).
POSITION_LOOP_GAIN_1_S = 10.0
FOLLOWING_ERROR_WINDOW_OFF = 0xFFFFFFFF
"""0x6065 value that switches following-error supervision off (CiA 402-2)."""


def clamp_int32(value: float) -> int:
    """``value`` rounded and saturated to INT32, the type of 0x606C and 0x60F4."""
    return max(-(2**31), min(2**31 - 1, round(value)))


def wrap_int32(value: float) -> int:
    """``value`` rounded and wrapped to INT32 (two's complement), as a drive's position
    counter 0x6064 runs over: a conveyor at 1 m/s in um passes 2^31 after 36 minutes,
    and a position that stood still there would read as a belt that stopped."""
    return (round(value) + 2**31) % 2**32 - 2**31


@dataclass(frozen=True, kw_only=True)
class ProfileLimits:
    """The profile's parameters, in drive units (see the module docstring).

    ``max_velocity`` 0x607F (units/s); ``acceleration`` 0x6083 and ``deceleration``
    0x6084 (units/s^2); ``quick_stop_deceleration`` 0x6085 (units/s^2). Profile position
    only: ``profile_velocity`` 0x6081 (units/s); ``following_error_window`` 0x6065
    (units; None or 0xFFFFFFFF: no supervision); ``following_error_timeout_s`` 0x6066
    converted from ms to s.

    Raises:
        DriveError: a following error window without a time out.
    """

    max_velocity: float
    acceleration: float
    deceleration: float
    quick_stop_deceleration: float
    profile_velocity: float | None = None
    following_error_window: int | None = None
    following_error_timeout_s: float | None = None

    def __post_init__(self) -> None:
        if self.following_error_window is not None and self.following_error_timeout_s is None:
            raise DriveError("a following error window (0x6065) needs a time out (0x6066)")


class MotionProfile:
    """The demand side of one drive axis in profile velocity or profile position mode.

    ``mode`` is the 0x6060 value the axis runs (:data:`MODE_PROFILE_VELOCITY` or
    :data:`MODE_PROFILE_POSITION`). The node calls :meth:`move` while OPERATION ENABLED,
    :meth:`stop` while QUICK STOP ACTIVE or FAULT REACTION ACTIVE, :meth:`hold` when the
    axis is disabled, and :meth:`velocity_command` for the speed to give the plant.

    Raises:
        DriveError: profile position with limits that have no profile velocity (0x6081).
    """

    def __init__(self, *, mode: int, limits: ProfileLimits) -> None:
        self.mode = mode
        self._limits = self._checked(limits)
        self.target_velocity = 0  # 0x60FF as last written, units/s
        self.target_position_input = 0  # 0x607A as last written, units
        self.target_position = 0.0  # the set-point being moved to, units
        self.set_points_accepted = 0  # 0x2001 on the singulator
        self.demand_velocity = 0.0  # ramp output, units/s
        self.demand_position = 0.0  # PP trajectory position, units
        self.following_error = 0  # 0x60F4, units
        self.following_error_since_s: float | None = None
        self.internal_limit = False  # statusword bit 11: 0x60FF beyond 0x607F
        # A PDO is applied atomically on a real drive, but canopen writes its mapped
        # objects one at a time in mapping order: with the controlword mapped before
        # 0x607A, a frame that both raises bit 4 and carries a new target would latch
        # the old one. The latch stays open for the rest of the frame (until the next
        # tick) and a target written then replaces the one just accepted.
        self._latch_open: tuple[float, bool] | None = None  # (base position, relative)

    @property
    def positioning(self) -> bool:
        """True in profile position mode."""
        return self.mode == MODE_PROFILE_POSITION

    @property
    def limits(self) -> ProfileLimits:
        """The parameters in force; set anew when one of them is written.

        Raises:
            DriveError: (on setting) profile position limits without 0x6081.
        """
        return self._limits

    @limits.setter
    def limits(self, limits: ProfileLimits) -> None:
        self._limits = self._checked(limits)

    def _checked(self, limits: ProfileLimits) -> ProfileLimits:
        if self.positioning and limits.profile_velocity is None:
            raise DriveError("profile position needs a profile velocity (0x6081)")
        return limits

    # --- set-points (profile position) ----------------------------------------------

    def accept_set_point(self, *, relative: bool) -> None:
        """Controlword bit 4 rose: move to 0x607A (added to the last target if
        ``relative``, controlword bit 6)."""
        self._latch_open = (self.target_position, relative)
        if relative:
            self.target_position += self.target_position_input
        else:
            self.target_position = float(self.target_position_input)
        self.set_points_accepted += 1

    def write_target_position(self, value: int) -> None:
        """0x607A written (units); replaces a set-point accepted earlier in the same frame."""
        self.target_position_input = value
        if self._latch_open is not None:
            base, relative = self._latch_open
            self.target_position = base + value if relative else float(value)

    def close_latch(self) -> None:
        """The frame that raised bit 4 has been applied whole (called once per tick)."""
        self._latch_open = None

    # --- the demand ------------------------------------------------------------------

    def hold(self, *, position: float) -> None:
        """A disabled axis: no velocity demand, and the position demand and set-point
        sit on the actual ``position`` (units), so enabling does not jump."""
        self.demand_velocity = 0.0
        self.demand_position = position
        self.target_position = position
        self.following_error_since_s = None

    def cut_velocity_demand(self) -> None:
        """The velocity demand drops to 0 at once (power stage off, or a node reset)."""
        self.demand_velocity = 0.0

    def stop(self, *, dt_s: float) -> bool:
        """Ramp the demand towards 0 with 0x6085 over ``dt_s`` (s); True once it is 0."""
        self._ramp(target=0.0, dt_s=dt_s, stop_decel=self._limits.quick_stop_deceleration)
        self.demand_position += self.demand_velocity * dt_s
        return self.demand_velocity == 0.0

    def move(self, *, dt_s: float, now_s: float, position_actual: float, halt: bool) -> bool:
        """Advance the demand by ``dt_s`` (s) at ``now_s`` (s); ``position_actual`` in
        units, ``halt`` is controlword bit 8. Returns True when the following error has
        stayed outside 0x6065 for 0x6066 (profile position only): the node trips."""
        limits = self._limits
        max_velocity = limits.max_velocity
        if not self.positioning:
            target = 0.0 if halt else float(self.target_velocity)
            self.internal_limit = abs(target) > max_velocity
            target = max(-max_velocity, min(max_velocity, target))
            self._ramp(target=target, dt_s=dt_s)
            return False
        # Profile position: velocity-limited, acceleration-limited approach to the target.
        assert limits.profile_velocity is not None  # see _checked
        max_velocity = min(max_velocity, limits.profile_velocity)
        error = self.target_position - self.demand_position
        decel = limits.deceleration
        approach = math.copysign(min(max_velocity, math.sqrt(2.0 * decel * abs(error))), error)
        if halt:
            approach = 0.0
        self._ramp(target=approach, dt_s=dt_s)
        self.demand_position += self.demand_velocity * dt_s
        if abs(self.target_position - self.demand_position) < 0.5 and abs(
            self.demand_velocity
        ) <= decel * max(dt_s, 1e-3):
            self.demand_position = self.target_position
            self.demand_velocity = 0.0
        return self._following_error_timed_out(now_s=now_s, position_actual=position_actual)

    def velocity_command(self, *, position_actual: float, enabled: bool) -> float:
        """The speed to command (units/s): the velocity demand, plus in profile position
        while ``enabled`` (OPERATION ENABLED) a proportional position loop on
        ``position_actual`` (units)."""
        command = self.demand_velocity
        if self.positioning and enabled:
            command += POSITION_LOOP_GAIN_1_S * (self.demand_position - position_actual)
        return command

    def status_bits(
        self, *, velocity_actual: int, position_actual: float, new_set_point: bool
    ) -> int:
        """The mode-specific statusword bits 10, 12 and 13 while OPERATION ENABLED.

        Profile velocity: 10 target reached (0x606C within 10 units/s of 0x60FF), 12 speed
        zero. Profile position: 10 target reached (demand on the set-point and
        ``position_actual`` within 10 units of it), 12 set-point acknowledge (mirrors
        ``new_set_point``, controlword bit 4), 13 following error.
        """
        word = 0
        if not self.positioning:
            if abs(velocity_actual - self.target_velocity) <= VELOCITY_WINDOW:
                word |= SW_TARGET_REACHED
            if abs(velocity_actual) <= ZERO_SPEED_THRESHOLD:
                word |= SW_OP_MODE_12
            return word
        if (
            self.demand_position == self.target_position
            and abs(position_actual - self.target_position) <= POSITION_WINDOW
        ):
            word |= SW_TARGET_REACHED
        if new_set_point:
            word |= SW_OP_MODE_12
        if self.following_error_since_s is not None:
            word |= SW_OP_MODE_13
        return word

    # --- internals -------------------------------------------------------------------

    def _ramp(self, *, target: float, dt_s: float, stop_decel: float | None = None) -> None:
        demand = self.demand_velocity
        if stop_decel is not None:
            step = stop_decel * dt_s
        elif abs(target) > abs(demand) and target * demand >= 0.0:
            step = self._limits.acceleration * dt_s
        else:
            step = self._limits.deceleration * dt_s
        if abs(target - demand) <= step:
            self.demand_velocity = target
        else:
            self.demand_velocity = demand + math.copysign(step, target - demand)

    def _following_error_timed_out(self, *, now_s: float, position_actual: float) -> bool:
        error = self.demand_position - position_actual
        self.following_error = clamp_int32(error)
        window = self._limits.following_error_window
        if window is None or window == FOLLOWING_ERROR_WINDOW_OFF or abs(error) <= window:
            self.following_error_since_s = None
            return False
        if self.following_error_since_s is None:
            self.following_error_since_s = now_s
            return False
        timeout_s = self._limits.following_error_timeout_s
        assert timeout_s is not None  # see ProfileLimits.__post_init__
        return now_s - self.following_error_since_s >= timeout_s
