"""The controller's configuration: YAML validated by pydantic, errors with file:line.

One frozen model tree, :class:`ControllerConfig`.  Every field carries its unit in its
name and a default where the paper or the data sheets give one; docs/controller.md lists
them all.  Between the rig and the real plant only the endpoints differ (gateway host and
port, CAN interface and channel, and the ``clock:`` section, which the rig's virtual time
sets): :func:`with_endpoints` derives the rig's variant at run time and
:func:`endpoint_free` gives the part that must be identical.

Errors: :func:`load_config` raises :class:`~controller.errors.ConfigError` whose message
names the file, the line (from the YAML parser's node marks) and the dotted field.
"""

from __future__ import annotations

import difflib
import enum
from collections.abc import Mapping
from pathlib import Path
from typing import Annotated, Any, Self

import yaml
from pydantic import BaseModel, ConfigDict, Field, ValidationError, model_validator

from controller.errors import ConfigError
from controller.scaling import BeamScale, DataFormat, DiagnosticLimits, SignalRange

PACKAGED_PLANT_CONFIG = Path(__file__).parent / "config" / "plant.yaml"

Register = Annotated[int, Field(ge=0, le=0xFFFF)]
PositiveS = Annotated[float, Field(gt=0.0)]


class _Frozen(BaseModel):
    model_config = ConfigDict(frozen=True, extra="forbid")


class ModbusFunction(enum.StrEnum):
    """Which function code reads the input image (FC 3 and FC 4 read the same space [A])."""

    HOLDING = "holding"
    INPUT = "input"


class GatewayConfig(_Frozen):
    """The BL20-PG-EN Modbus TCP server and the poll loop."""

    host: str = Field(min_length=1)
    port: int = Field(default=502, ge=1, le=65535)
    unit_id: int = Field(default=1, ge=0, le=255)
    poll_period_s: PositiveS = 0.040
    request_timeout_s: PositiveS = 0.030
    read_function: ModbusFunction = ModbusFunction.HOLDING
    reconnect_initial_s: PositiveS = 0.1
    reconnect_max_s: PositiveS = 2.0
    loss_polls_to_safe_state: int = Field(default=5, ge=1)
    watchdog_preset_ms: int | None = Field(default=None, ge=0, le=65535)
    claim_write_permission: bool = False
    verify_outputs: bool = False
    refused_writes_to_safe_state: int = Field(default=1, ge=1)
    write_loss_polls_to_safe_state: int = Field(default=5, ge=1)


class ChannelConfig(_Frozen):
    """One analog channel in the packed input image."""

    address: Register
    signal_range: SignalRange
    data_format: DataFormat = DataFormat.STANDARD_16BIT


class StationConfig(_Frozen):
    """The station map: which register holds which signal (docs/architecture.md, "The
    default station")."""

    lah1_leading: ChannelConfig = ChannelConfig(address=0, signal_range=SignalRange.MA_4_20)
    lah1_trailing: ChannelConfig = ChannelConfig(address=1, signal_range=SignalRange.MA_4_20)
    lah2_leading: ChannelConfig = ChannelConfig(address=2, signal_range=SignalRange.MA_4_20)
    lah2_trailing: ChannelConfig = ChannelConfig(address=3, signal_range=SignalRange.MA_4_20)
    lav_leading: ChannelConfig = ChannelConfig(address=4, signal_range=SignalRange.V_0_10)
    lav_trailing: ChannelConfig = ChannelConfig(address=5, signal_range=SignalRange.V_0_10)
    input_start_register: Register = 0x0000
    status_register: Register = 0x0008
    group_diagnostic_register: Register = 0x0009
    group_diagnostic_words: int = Field(default=1, ge=0, le=8)
    status_fault_mask: int = Field(default=0xFFF7, ge=0, le=0xFFFF)
    output_register: Register = 0x0800
    slip_alarm_bit: int = Field(default=0, ge=0, le=15)
    sensor_fault_bit: int = Field(default=1, ge=0, le=15)
    running_bit: int = Field(default=2, ge=0, le=15)
    safe_state_bit: int | None = Field(default=3, ge=0, le=15)
    running_toggle_s: PositiveS = 0.5
    over_mA: float = 20.2
    under_mA: float = 3.8
    wire_break_mA: float = 3.0
    over_V: float = 10.1

    def channels(self) -> dict[str, ChannelConfig]:
        """The six sensor channels by name."""
        return {
            "lah1_leading": self.lah1_leading,
            "lah1_trailing": self.lah1_trailing,
            "lah2_leading": self.lah2_leading,
            "lah2_trailing": self.lah2_trailing,
            "lav_leading": self.lav_leading,
            "lav_trailing": self.lav_trailing,
        }

    def input_words(self) -> int:
        """Registers to read from ``input_start_register`` to cover every mapped word."""
        last = max(
            [c.address for c in self.channels().values()]
            + [self.status_register]
            + [self.group_diagnostic_register + self.group_diagnostic_words - 1]
        )
        return last - self.input_start_register + 1

    def limits(self) -> DiagnosticLimits:
        """The diagnostic thresholds as the scaling module wants them."""
        return DiagnosticLimits(
            over_mA=self.over_mA,
            under_mA=self.under_mA,
            wire_break_mA=self.wire_break_mA,
            over_V=self.over_V,
        )

    @model_validator(mode="after")
    def _registers_inside_image(self) -> Self:
        for name, channel in self.channels().items():
            if channel.address < self.input_start_register:
                raise ValueError(f"{name}.address is below input_start_register")
        bits = [self.slip_alarm_bit, self.sensor_fault_bit, self.running_bit]
        if self.safe_state_bit is not None:
            bits.append(self.safe_state_bit)
        if len(set(bits)) != len(bits):
            raise ValueError(
                "the output bits (slip alarm, sensor fault, running, safe state) must differ"
            )
        return self


class LineArrayConfig(_Frozen):
    """Geometry and analog scaling of one line array.

    ``first_beam_m`` is beam 1's position: along the belt for an LAH (beam 1 upstream),
    above the belt for the LAV (beam 1 at the belt).  ``signal_lo``/``signal_hi`` are
    the signal at b = 0 and b = N; ``nothing_blocked_signal`` defaults to ``signal_lo``.
    ``latency_s`` is how old a reading is when the controller gets it (the array's scan,
    the module's input filter and conversion): positions are compared with the belt
    position of that instant.  ``latency_spread_s`` is by how much that age varies from
    poll to poll (the array's scan period plus the module's conversion period: a
    reading is held between updates); the slip detector widens an edge's quantization
    by the belt's travel in that time.
    """

    beams: int = Field(ge=2, le=4096)
    pitch_m: PositiveS
    first_beam_m: float = 0.0
    signal_lo: float
    signal_hi: float
    nothing_blocked_signal: float | None = None
    height_m: float = Field(default=0.0, ge=0.0)
    x_m: float = 0.0
    latency_s: float = Field(default=0.0, ge=0.0, le=0.5)
    latency_spread_s: float = Field(default=0.0, ge=0.0, le=0.5)

    def scale(self) -> BeamScale:
        """The :class:`~controller.scaling.BeamScale` of this array."""
        nothing = (
            self.signal_lo if self.nothing_blocked_signal is None else self.nothing_blocked_signal
        )
        return BeamScale(
            beams=self.beams, lo=self.signal_lo, hi=self.signal_hi, nothing_blocked=nothing
        )


class SensorsConfig(_Frozen):
    """The three line arrays of the paper (Table III) and the run-length filter beta."""

    lah1: LineArrayConfig = LineArrayConfig(
        beams=120, pitch_m=0.005, signal_lo=4.0, signal_hi=20.0, height_m=0.05
    )
    lah2: LineArrayConfig = LineArrayConfig(
        beams=120, pitch_m=0.005, signal_lo=4.0, signal_hi=20.0, height_m=0.01
    )
    lav: LineArrayConfig = LineArrayConfig(
        beams=128, pitch_m=0.0025, first_beam_m=0.0025, signal_lo=0.0, signal_hi=10.0
    )
    beta: int = Field(default=1, ge=1, le=16)
    stuck_beam_s: PositiveS = 0.3


class SlipEstimator(enum.StrEnum):
    """Which slip detector raises do0."""

    PAPER = "paper"
    DRIFT = "drift"


class SurfaceReference(enum.StrEnum):
    """What LAH1's objects ride: a conveyor (its drive's position) or a surface LAH2 sees."""

    DRIVE = "drive"
    LAH2 = "lah2"


class SlipConfig(_Frozen):
    """Slip detection: the paper's (5)+(6) or our drift detector."""

    estimator: SlipEstimator = SlipEstimator.DRIFT
    v_m_m_s: PositiveS = 0.30
    drift_threshold_m: PositiveS = 0.003
    drift_per_speed_s: float = Field(default=0.003, ge=0.0, le=0.1)
    reference_samples: int = Field(default=5, ge=1)
    smoothing_samples: int = Field(default=1, ge=1)
    jump_m: PositiveS = 0.03
    alarm_hold_s: PositiveS = 1.0
    lah2_settle_s: float = Field(default=0.4, ge=0.0)
    surface_reference: SurfaceReference = SurfaceReference.DRIVE
    surface_jump_m: PositiveS = 0.1


class TriggerMode(enum.StrEnum):
    """When the singulator fires."""

    PREDICTIVE = "predictive"
    NEXT_POLL = "next-poll"


class SpeedLaw(enum.StrEnum):
    """How C1's speed is chosen towards E_D."""

    PAPER_14 = "14"
    LAG_AWARE = "14-lag"


class SingulationConfig(_Frozen):
    """Singulation: law (14), envelope (15) and the trigger.

    ``e_d_m`` is E_D, the front-edge position on LAH1's axis (same frame as
    ``sensors.lah1.first_beam_m``) at which the fingers execute.
    """

    cycle_s: PositiveS = 1.0
    e_d_m: float = 0.5
    v_min_m_s: float = Field(default=0.05, ge=0.0)
    v_max_m_s: PositiveS = 2.0
    tau_s: PositiveS = 0.25
    mu: PositiveS = 0.5
    c1_speed_m_s: float = Field(default=0.30, ge=0.0)
    c2_speed_m_s: float = Field(default=0.46, ge=0.0)
    use_law_14: bool = True
    blind_speed: bool = True
    lah_sighting: bool = True
    c2_pitch: bool = False
    c2_v_max_m_s: PositiveS = 1.0
    c2_tau_s: PositiveS = 0.25
    transfer_delay_s: float = Field(default=0.24, ge=0.0)
    law: SpeedLaw = SpeedLaw.LAG_AWARE
    trigger_mode: TriggerMode = TriggerMode.PREDICTIVE
    trigger_latency_s: float = Field(default=0.0, ge=0.0)
    front_window: int = Field(default=8, ge=1)
    finger_pitch_counts: int = Field(default=1571, ge=1)
    min_trigger_interval_s: float = Field(default=0.2, ge=0.0)
    match_tolerance_m: PositiveS = 0.08

    @model_validator(mode="after")
    def _speeds_ordered(self) -> Self:
        if self.v_max_m_s <= self.v_min_m_s:
            raise ValueError("v_max_m_s must exceed v_min_m_s")
        return self


class CanConfig(_Frozen):
    """The CAN bus (python-can interface/channel) and the CiA 402 nodes (CiA 301 ids).

    ``options`` are extra keyword arguments for ``can.Bus`` (e.g. ``host`` and ``port``
    for python-can's ``socketcand`` interface in the rig).
    """

    interface: str = Field(min_length=1)
    channel: str = Field(min_length=1)
    bitrate: int | None = 500_000
    options: dict[str, str | int | float] = Field(default_factory=dict)
    c1_node_id: int = Field(default=1, ge=1, le=127)
    c2_node_id: int = Field(default=2, ge=1, le=127)
    singulator_node_id: int = Field(default=3, ge=1, le=127)
    configure_pdos: bool = True
    tpdo_event_timer_ms: int = Field(default=10, ge=1, le=65535)
    actuals_inhibit_time_ms: float = Field(default=8.0, ge=0.0, le=6553.5)
    heartbeat_producer_ms: int = Field(default=100, ge=1, le=65535)
    heartbeat_timeout_s: PositiveS = 0.5
    tpdo_timeout_s: PositiveS = 0.25
    sdo_timeout_s: PositiveS = 0.3
    enable_timeout_s: PositiveS = 2.0
    safe_stop_decel_m_s2: PositiveS = 4.0
    profile_accel_m_s2: PositiveS = 4.0
    trigger_ack_timeout_s: PositiveS = 0.004
    trigger_repeats: int = Field(default=2, ge=0, le=10)

    @model_validator(mode="after")
    def _distinct_ids(self) -> Self:
        ids = [self.c1_node_id, self.c2_node_id, self.singulator_node_id]
        if len(set(ids)) != len(ids):
            raise ValueError("node ids must be distinct")
        return self


class DrivesConfig(_Frozen):
    """Judging the drives' actual values: tracking of the conveyors and the freshness
    echo (docs/controller.md, "Drive data: age and tracking"; the age limit itself is
    ``can.tpdo_timeout_s``)."""

    tracking_check: bool = True
    tracking_band_m_s: float = Field(default=0.02, gt=0.0)
    tracking_band_fraction: float = Field(default=0.10, ge=0.0, le=1.0)
    tracking_lag_s: float = Field(default=0.25, ge=0.0, le=10.0)
    tracking_window_s: PositiveS = 0.12
    tracking_fault_s: PositiveS = 0.2
    tracking_start_s: PositiveS = 2.0
    echo_after_stop_s: float = Field(default=0.5, ge=0.0)


class SafetyConfig(_Frozen):
    """Safe-state causes and recovery."""

    sensor_fault_polls: int = Field(default=2, ge=1)
    recovery_healthy_polls: int = Field(default=25, ge=1)
    auto_recover: bool = True
    max_consecutive_overruns: int = Field(default=10, ge=1)


class ClockKind(enum.StrEnum):
    """Where the controller's time comes from."""

    MONOTONIC = "monotonic"
    SERVED = "served"


class ClockConfig(_Frozen):
    """The controller's clock: ``monotonic`` in production; ``served`` is the rig's
    virtual time (docs/virtual-time.md), a time service on ``host``:``port`` that the
    rig writes into the config, like the endpoints."""

    kind: ClockKind = ClockKind.MONOTONIC
    host: str = Field(default="127.0.0.1", min_length=1)
    port: int | None = Field(default=None, ge=1, le=65535)
    connect_timeout_s: PositiveS = 5.0

    @model_validator(mode="after")
    def _served_has_a_port(self) -> Self:
        if self.kind is ClockKind.SERVED and self.port is None:
            raise ValueError(
                "kind served needs port (the rig's time service); production uses kind monotonic"
            )
        return self


class SensorChecksConfig(_Frozen):
    """Checks of the readings against each other and against the belt
    (controller/plausibility.py; docs/controller.md, "Sensor checks")."""

    stale_after_s: PositiveS = 0.2
    stale_min_speed_m_s: PositiveS = 0.1
    edge_band_m: float = Field(default=0.010, ge=0.0)
    implausible_polls: int = Field(default=3, ge=1)
    fault_recurrences: int = Field(default=3, ge=1)
    fault_window_s: PositiveS = 2.0


class ProcessConfig(_Frozen):
    """How the controller's process asks the OS to run it.

    ``realtime_priority``: the poll loop's thread under SCHED_FIFO at this priority
    (1..99), as a controller on a PREEMPT_RT IPC runs; None: the normal scheduler. The
    OS must allow it (root or CAP_SYS_NICE); refused, the controller logs it and runs on.
    python-can's reader thread keeps the normal scheduler."""

    realtime_priority: int | None = Field(default=None, ge=1, le=99)


class LogConfig(_Frozen):
    """The JSON lines event log (``path`` null: standard error)."""

    path: str | None = None


class ControllerConfig(_Frozen):
    """The whole controller configuration (one YAML file)."""

    gateway: GatewayConfig
    station: StationConfig = StationConfig()
    sensors: SensorsConfig = SensorsConfig()
    slip: SlipConfig = SlipConfig()
    singulation: SingulationConfig = SingulationConfig()
    can: CanConfig
    drives: DrivesConfig = DrivesConfig()
    safety: SafetyConfig = SafetyConfig()
    sensor_checks: SensorChecksConfig = SensorChecksConfig()
    process: ProcessConfig = ProcessConfig()
    log: LogConfig = LogConfig()
    clock: ClockConfig = ClockConfig()


def _line_map(
    node: yaml.Node, path: tuple[str | int, ...], out: dict[tuple[str | int, ...], int]
) -> None:
    out[path] = node.start_mark.line + 1
    if isinstance(node, yaml.MappingNode):
        for key_node, value_node in node.value:
            key = key_node.value if isinstance(key_node, yaml.ScalarNode) else str(key_node)
            out[(*path, key)] = key_node.start_mark.line + 1
            _line_map(value_node, (*path, key), out)
            out[(*path, key)] = key_node.start_mark.line + 1
    elif isinstance(node, yaml.SequenceNode):
        for index, item in enumerate(node.value):
            _line_map(item, (*path, index), out)


def line_of(lines: dict[tuple[str | int, ...], int], loc: tuple[str | int, ...]) -> int:
    """The line of ``loc``, else of its nearest enclosing key (1 when none is known)."""
    for end in range(len(loc), -1, -1):
        if loc[:end] in lines:
            return lines[loc[:end]]
    return 1


def yaml_with_lines(text: str) -> tuple[Any, dict[tuple[str | int, ...], int]]:
    """Parse YAML text once: the data (as ``yaml.safe_load``) and the line of every key
    and list item (from the parser's node marks; the rig's scenario files use it too).

    Raises:
        yaml.YAMLError: the text is not YAML.
    """
    loader = yaml.SafeLoader(text)
    try:
        node = loader.get_single_node()
        data = loader.construct_document(node) if node is not None else None
    finally:
        loader.dispose()
    lines: dict[tuple[str | int, ...], int] = {}
    if node is not None:
        _line_map(node, (), lines)
    return data, lines


def extra_key_hint(model: type[BaseModel], error: Mapping[str, Any]) -> str:
    """For pydantic's ``extra_forbidden`` error: ``" (did you mean 'poll_period_s'?)"``,
    the closest field names of the section that holds the unknown key ("" for other
    errors, or when none is close). The config's sections are plain nested models, so
    the section is found by field name alone; the rig has a fuller walk of its own in
    common/field_hints.py (the controller imports nothing of the project)."""
    loc = tuple(error.get("loc", ()))
    if error.get("type") != "extra_forbidden" or not loc or not isinstance(loc[-1], str):
        return ""
    section: Any = model
    for part in loc[:-1]:
        field = section.model_fields.get(part) if isinstance(part, str) else None
        if field is None or not (
            isinstance(field.annotation, type) and issubclass(field.annotation, BaseModel)
        ):
            return ""
        section = field.annotation
    close = difflib.get_close_matches(loc[-1], list(section.model_fields), n=3)
    return " (did you mean " + " or ".join(map(repr, close)) + "?)" if close else ""


def parse_config(text: str, *, source: str) -> ControllerConfig:
    """Parse and validate YAML text; ``source`` names it in errors.

    Raises:
        ConfigError: unparsable YAML or a field that fails validation, as
            ``"<source>:<line>: <dotted.field>: <reason>"`` (one line per problem).
    """
    try:
        data, lines = yaml_with_lines(text)
    except yaml.YAMLError as exc:
        mark = getattr(exc, "problem_mark", None)
        line = mark.line + 1 if mark is not None else 1
        raise ConfigError(f"{source}:{line}: YAML syntax error: {exc}") from exc
    if not isinstance(data, dict):
        raise ConfigError(f"{source}:1: the file must hold a mapping of sections")
    try:
        return ControllerConfig.model_validate(data)
    except ValidationError as exc:
        problems = []
        for error in exc.errors():
            loc = tuple(error["loc"])
            field = ".".join(str(part) for part in loc) or "(top level)"
            hint = extra_key_hint(ControllerConfig, error)
            problems.append(f"{source}:{line_of(lines, loc)}: {field}: {error['msg']}{hint}")
        raise ConfigError("\n".join(problems)) from exc


def load_config(path: str | Path) -> ControllerConfig:
    """Read and validate a YAML config file.

    Raises:
        ConfigError: unreadable file, bad YAML or invalid fields (see :func:`parse_config`).
    """
    file = Path(path)
    try:
        text = file.read_text(encoding="utf-8")
    except OSError as exc:
        raise ConfigError(f"{file}: cannot read: {exc.strerror}") from exc
    return parse_config(text, source=str(file))


ENDPOINT_FIELDS: dict[str, tuple[str, ...] | None] = {
    "gateway": ("host", "port"),
    "can": ("interface", "channel", "bitrate", "options"),
    "clock": None,
}
"""The fields that may differ between the rig and the plant (docs/architecture.md); None
is a whole section (the clock: the rig's virtual time serves it)."""


def endpoint_free(config: ControllerConfig) -> dict[str, Any]:
    """The config as a plain dict without the endpoint fields (what must not differ)."""
    data = config.model_dump(mode="json")
    for section, fields in ENDPOINT_FIELDS.items():
        if fields is None:
            data.pop(section, None)
            continue
        for field in fields:
            data[section].pop(field, None)
    return data


def with_endpoints(
    config: ControllerConfig,
    *,
    gateway_host: str,
    gateway_port: int,
    can_interface: str,
    can_channel: str,
    can_bitrate: int | None = None,
    can_options: dict[str, str | int | float] | None = None,
    clock: ClockConfig | None = None,
) -> ControllerConfig:
    """The same config pointed at other endpoints (e.g. the rig: 127.0.0.1, socketcand)
    and, with ``clock``, another clock (the rig's virtual time; None keeps the config's).

    The result is re-validated.

    Raises:
        ConfigError: the new endpoints are invalid.
    """
    data = config.model_dump(mode="json")
    data["gateway"].update(host=gateway_host, port=gateway_port)
    data["can"].update(
        interface=can_interface,
        channel=can_channel,
        bitrate=can_bitrate,
        options=dict(can_options or {}),
    )
    if clock is not None:
        data["clock"] = clock.model_dump(mode="json")
    try:
        return ControllerConfig.model_validate(data)
    except ValidationError as exc:
        raise ConfigError(f"endpoints rejected: {exc}") from exc
