"""Analyses of what the controller read: the paper's method applied by the rig to the
recorded interface traffic, against the plant truth.

- :func:`station_readings`: every input image the controller read (``modbus.jsonl``),
  decoded with the controller's own station map and scaling (its pure functions), so
  the rig sees exactly the numbers the controller saw.
- :func:`profile_errors`: Example 1's x-error of the LAV profile for the design
  configurations DC-A (the specified speed input), DC-B (the drive's velocity actual, the
  encoder, from its TPDO on the bus) and DC-C (the object's velocity from LAH1 by (5)).
- :func:`platform_identification`: Example 2's log-decrement identification (11)-(12)
  from the rods seen by LAH2.
- :func:`sensor_accuracy`: Table IV's accuracy experiment, the LAH1 readings of an
  object against its truth (position, velocity by (5), acceleration by (5) on those).
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from controller.profile import LavColumn, ProfileSource, column_speeds_m_s, lav_column
from controller.station import StationReading, decode_image
from controller.sysid import PlatformIdentification, identify_platform
from controller.velocity import backward_difference_velocity_m_s
from rig.evaluate.loaded import RunData


def station_readings(data: RunData) -> list[tuple[float, StationReading]]:
    """(plant time, decoded image) of every successful input-image read."""
    cfg = data.config
    start = cfg.station.input_start_register
    out = []
    for r in data.records.modbus:
        if r.reads_registers_at(start) and r.response == "ok" and r.values:
            reading = decode_image(image=list(r.values), station=cfg.station, sensors=cfg.sensors)
            out.append((data.t(r.clock_s), reading))
    return out


def drive_velocity_actual(data: RunData, node_id: int) -> list[tuple[float, float]]:
    """(plant time, m/s) of the drive's velocity actual (0x606C, mm/s) as its TPDO
    carried it: TPDO1 after the statusword when the controller maps the PDOs itself
    (controller/drives.py), else the EDS default, TPDO2 ahead of the position."""
    samples = data.decoder.velocity_actuals(node_id)
    return [(data.t(t), velocity_mm_s / 1000.0) for t, velocity_mm_s in samples]


def _latest(samples: list[tuple[float, float]], at_s: float, default: float) -> float:
    value = default
    for t, v in samples:
        if t > at_s:
            break
        value = v
    return value


@dataclass(frozen=True, kw_only=True)
class ProfileErrors:
    """x-error(k) = |x(k) - x^(k)| of each LAV column, per design configuration (m)."""

    times_s: list[float]
    errors_m: dict[str, list[float]]  # "DC-A", "DC-B", "DC-C"


def profile_errors(data: RunData, *, object_index: int = 1) -> ProfileErrors:
    """Example 1's comparison over the polls in which the LAV saw the object.

    x(k), the truth, is how far the object travelled since the first column; x^(k)
    sums T v(i) of each DC's speed over the previous polls (4a, 4b).
    """
    cfg = data.config
    readings = station_readings(data)
    t_trace = data.trace["plant_time_s"]
    encoder = drive_velocity_actual(data, cfg.can.c1_node_id)
    columns: list[LavColumn | None] = []
    times: list[float] = []
    leading: list[float | None] = []
    trailing: list[float | None] = []
    for at_s, r in readings:
        columns.append(
            lav_column(
                first_beam=r.lav_first_beam,
                last_beam=r.lav_last_beam,
                first_beam_m=cfg.sensors.lav.first_beam_m,
                pitch_m=cfg.sensors.lav.pitch_m,
            )
        )
        times.append(at_s)
        leading.append(r.lah1.leading_m if r.lah1 is not None else None)
        trailing.append(r.lah1.trailing_m if r.lah1 is not None else None)
    commanded = [float(np.interp(t, t_trace, data.trace["c1_speed_cmd_m_s"])) for t in times]
    enc = [_latest(encoder, t, 0.0) for t in times]
    obj: list[float | None] = [None, None]
    for k in range(2, len(times)):
        # (5) on whichever edge LAH1 saw in all three polls, the leading one first
        period = (times[k] - times[k - 2]) / 2.0
        estimate = None
        for edges in (leading, trailing):
            e0, e1, e2 = edges[k], edges[k - 1], edges[k - 2]
            if e0 is not None and e1 is not None and e2 is not None:
                estimate = backward_difference_velocity_m_s(
                    edge_m=e0, previous_edge_m=e1, before_previous_edge_m=e2, period_s=period
                )
                break
        obj.append(estimate)
    front = data.trace[f"obj{object_index}_front_m"]
    used = [i for i, c in enumerate(columns) if c is not None]
    result: dict[str, list[float]] = {}
    if not used:
        return ProfileErrors(times_s=[], errors_m={"DC-A": [], "DC-B": [], "DC-C": []})
    first, last = used[0], used[-1]
    truth0 = float(np.interp(times[first], t_trace, front))
    for label, source in (
        ("DC-A", ProfileSource.DC_A),
        ("DC-B", ProfileSource.DC_B),
        ("DC-C", ProfileSource.DC_C),
    ):
        speeds = column_speeds_m_s(
            source=source, commanded_m_s=commanded, encoder_m_s=enc, object_m_s=obj
        )
        errors = []
        x_hat = 0.0
        for k in range(first, last + 1):
            if k > first:
                x_hat += speeds[k - 1] * (times[k] - times[k - 1])
            truth = float(np.interp(times[k], t_trace, front)) - truth0
            if columns[k] is not None:
                errors.append(abs(truth - x_hat))
        result[label] = errors
    return ProfileErrors(times_s=[times[i] for i in used], errors_m=result)


def lost_travel_m(data: RunData, *, object_index: int = 1) -> float:
    """Truth: how far the object fell behind the belt while it slipped (m), the integral
    of belt speed minus object speed over its slipping samples."""
    t = data.trace["plant_time_s"]
    rel = data.trace["c1_speed_m_s"] - data.trace[f"obj{object_index}_speed_m_s"]
    slipping = data.trace[f"obj{object_index}_slipping"].astype(bool)
    dt = np.diff(t, prepend=t[0])
    return float(np.sum(rel * dt * slipping))


def platform_positions(data: RunData) -> tuple[list[float], list[float]]:
    """Platform displacement seen by LAH2 (mean of its two edges, the two rods), from
    rest; the rest position comes from the first peak-trough-peak triple, which is
    exact for a damped sinusoid: r = (P1 P2 - Q^2) / (P1 + P2 - 2 Q)."""
    times, values = [], []
    for at_s, r in station_readings(data):
        if r.lah2 is not None and r.lah2.leading_m is not None and r.lah2.trailing_m is not None:
            times.append(at_s)
            values.append(0.5 * (r.lah2.leading_m + r.lah2.trailing_m))
    x = np.asarray(values)
    if len(x) < 5:
        return times, values
    peaks = [i for i in range(1, len(x) - 1) if x[i] > x[i - 1] and x[i] >= x[i + 1]]
    troughs = [i for i in range(1, len(x) - 1) if x[i] < x[i - 1] and x[i] <= x[i + 1]]
    rest = float(np.median(x))
    for p1 in peaks:
        q = next((i for i in troughs if i > p1), None)
        p2 = next((i for i in peaks if q is not None and i > q), None)
        if q is not None and p2 is not None:
            denom = x[p1] + x[p2] - 2 * x[q]
            if denom > 0:
                rest = float((x[p1] * x[p2] - x[q] ** 2) / denom)
            break
    return times, [v - rest for v in values]


def platform_identification(
    data: RunData, *, spring_N_m: float, min_amplitude_m: float = 0.02
) -> PlatformIdentification:
    """(11)-(12) from LAH2 by the controller's own identification
    (:func:`controller.sysid.identify_platform`): the decrement fitted by least squares
    over every extremum above ``min_amplitude_m`` (smaller ones are a few beam pitches,
    quantization rules them), refined over the samples between them.
    Raises ControllerError with fewer than 3 usable extrema."""
    times, x = platform_positions(data)
    return identify_platform(
        times_s=times,
        positions_m=x,
        spring_stiffness_N_m=spring_N_m,
        min_amplitude_m=min_amplitude_m,
    )


@dataclass(frozen=True, kw_only=True)
class ReadingErrors:
    """Table IV's errors: reading minus truth at each reading used (signed; None where
    (5) had no three edges behind it). Position in m, velocity in m/s, acceleration in
    m/s2."""

    times_s: tuple[float, ...]
    position_m: tuple[float, ...]
    velocity_m_s: tuple[float | None, ...]
    acceleration_m_s2: tuple[float | None, ...]


def _backward_differences(
    times_s: Sequence[float], values: Sequence[float | None]
) -> list[float | None]:
    """(5) at every sample that has two samples before it, all three present."""
    out: list[float | None] = [None] * len(values)
    for k in range(2, len(values)):
        e0, e1, e2 = values[k], values[k - 1], values[k - 2]
        if e0 is not None and e1 is not None and e2 is not None:
            out[k] = backward_difference_velocity_m_s(
                edge_m=e0,
                previous_edge_m=e1,
                before_previous_edge_m=e2,
                period_s=(times_s[k] - times_s[k - 2]) / 2.0,
            )
    return out


def reading_errors(
    *,
    times_s: Sequence[float],
    edges_m: Sequence[float | None],
    truth_m: Sequence[float],
    truth_speed_m_s: Sequence[float],
    truth_acceleration_m_s2: Sequence[float],
    readings: int,
    from_s: float = 0.0,
) -> ReadingErrors:
    """Table IV from one edge's readings (one per poll, None where the array reported
    none) and the truth at the same instants: the first ``readings`` polls at or after
    ``from_s`` with an edge. The velocity is the paper's (5) on three edges, as the
    controller computes it; the acceleration is (5) once more on three such velocities
    (the polls before ``from_s`` give both their history)."""
    n = len(times_s)
    if not n == len(edges_m) == len(truth_m) == len(truth_speed_m_s):
        raise ValueError("readings and truth must have one value per poll")
    if len(truth_acceleration_m_s2) != n:
        raise ValueError("readings and truth must have one value per poll")
    velocity = _backward_differences(times_s, edges_m)
    acceleration = _backward_differences(times_s, velocity)
    used = [k for k in range(n) if times_s[k] >= from_s and edges_m[k] is not None][:readings]
    position: list[float] = []
    for k in used:
        edge = edges_m[k]
        assert edge is not None  # selected above
        position.append(edge - truth_m[k])
    v_errors: list[float | None] = []
    a_errors: list[float | None] = []
    for k in used:
        v, a = velocity[k], acceleration[k]
        v_errors.append(None if v is None else v - truth_speed_m_s[k])
        a_errors.append(None if a is None else a - truth_acceleration_m_s2[k])
    return ReadingErrors(
        times_s=tuple(times_s[k] for k in used),
        position_m=tuple(position),
        velocity_m_s=tuple(v_errors),
        acceleration_m_s2=tuple(a_errors),
    )


TRUTH_DERIVATIVE_HALF_STEP_S = 0.005
"""The truth's acceleration is the central difference of its speed over +-5 ms (the
trace is sampled at the ticker and at every request, unevenly)."""


def sensor_accuracy(
    data: RunData, *, object_index: int = 1, readings: int = 50, from_s: float = 0.0
) -> ReadingErrors:
    """Table IV from a run: the LAH1 leading edge the controller read at each poll
    (``modbus.jsonl`` decoded as the controller decodes it) against the object's front
    in the controller's LAH1 frame (the truth, ``trace.parquet``), the object's speed
    (the paper's tachometer) and its derivative."""
    cfg = data.config
    # the controller's LAH1 frame: its first beam is first_beam_m, at lah1_x_m on the plant
    frame_origin_m = data.plan.geometry.lah1_x_m - cfg.sensors.lah1.first_beam_m
    t_trace = data.trace["plant_time_s"]
    front = data.trace[f"obj{object_index}_front_m"]
    speed = data.trace[f"obj{object_index}_speed_m_s"]
    times, edges, truth, truth_v, truth_a = [], [], [], [], []
    h = TRUTH_DERIVATIVE_HALF_STEP_S
    for at_s, r in station_readings(data):
        times.append(at_s)
        edges.append(r.lah1.leading_m if r.lah1 is not None else None)
        truth.append(float(np.interp(at_s, t_trace, front)) - frame_origin_m)
        truth_v.append(float(np.interp(at_s, t_trace, speed)))
        ahead = float(np.interp(at_s + h, t_trace, speed))
        behind = float(np.interp(at_s - h, t_trace, speed))
        truth_a.append((ahead - behind) / (2.0 * h))
    return reading_errors(
        times_s=times,
        edges_m=edges,
        truth_m=truth,
        truth_speed_m_s=truth_v,
        truth_acceleration_m_s2=truth_a,
        readings=readings,
        from_s=from_s,
    )
