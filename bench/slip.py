"""Slip-detection benchmark: the paper's (5)+(6) against our drift detector.

    python bench/slip.py [--runs 100] [--tune-runs 300] [--seed 1]

An object (0.2 m long) rides C1 at 0.30 m/s through LAH1 (120 beams at 5 mm, 4-20 mA).
Both detectors see the same signals through the controller's own decoding
(controller.scaling): last/first beam blocked -> Banner scaling -> analog noise ->
16-bit ADC word -> mA -> beam -> metres; the belt from the C1 drive's actual values
(velocity in mm/s with 2 mm/s noise, position in um).  Live-object edge jitter
sigma 1 mm, analog noise sigma 0.02 mA, a belt-speed ripple of +-2 %, random phases.

Slip: from a random onset the object falls behind the belt with a trapezoid relative
speed (0.1 s ramp, 0.3 s at the peak, 0.1 s ramp down), peaks 0.05 .. 0.5 m/s.

Tuning, per detector and t_s: the threshold is the largest statistic seen on
``--tune-runs`` no-slip tuning runs times 1.05 (zero false alarms on them).  Evaluation
uses fresh seeds: false alarms = no-slip evaluation runs with any alarm plus slip runs
alarmed before the onset; latency = first alarm after the onset, within 0.7 s.
Bounded: fixed run counts and a 110 s wall-clock cap.
Goal (issue 5): our latency at most half the paper detector's.
"""

from __future__ import annotations

import argparse
import math
import random
import statistics
import sys
import time
from dataclasses import dataclass
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from controller.config import PACKAGED_PLANT_CONFIG, load_config
from controller.edges import decode_edge_pair
from controller.scaling import (
    BeamScale,
    DataFormat,
    SignalRange,
    beam_to_signal,
    raw_to_signal,
    signal_to_beam,
    signal_to_raw,
)
from controller.velocity import DriftSlipDetector, PaperSlipDetector

BEAMS = 120
PITCH_M = 0.005
SCALE = BeamScale(beams=BEAMS, lo=4.0, hi=20.0, nothing_blocked=4.0)
BELT_M_S = 0.30
LENGTH_M = 0.2
RUN_S = 1.2
ANALOG_SIGMA_MA = 0.02
JITTER_SIGMA_M = 0.001
SPEED_NOISE_M_S = 0.002
PEAKS_M_S = (0.05, 0.1, 0.2, 0.3, 0.5)
PERIODS_S = (0.010, 0.020, 0.040)
WINDOW_S = 0.7
WALL_CAP_S = 110.0
_PLANT = load_config(PACKAGED_PLANT_CONFIG)
REFERENCE_SAMPLES = _PLANT.slip.reference_samples  # the drift detector as shipped
SMOOTHING = _PLANT.slip.smoothing_samples


def measured_beam(beam: int | None, rng: random.Random) -> int | None:
    """Through the wire: beam -> mA + noise -> ADC word -> mA -> beam (controller code)."""
    signal = beam_to_signal(beam=beam, scale=SCALE)
    raw = signal_to_raw(
        signal=signal + rng.gauss(0.0, ANALOG_SIGMA_MA), signal_range=SignalRange.MA_4_20
    )
    current = raw_to_signal(
        raw=raw, signal_range=SignalRange.MA_4_20, data_format=DataFormat.STANDARD_16BIT
    )
    return signal_to_beam(signal=current, scale=SCALE)


def relative_slip(t_s: float, onset_s: float, peak_m_s: float) -> tuple[float, float]:
    """(relative speed, relative displacement) of the object against the belt."""
    ramp, hold = 0.1, 0.3
    x = t_s - onset_s
    if x <= 0.0 or peak_m_s == 0.0:
        return 0.0, 0.0
    a = peak_m_s / ramp
    if x < ramp:
        return a * x, 0.5 * a * x * x
    d1 = 0.5 * peak_m_s * ramp
    if x < ramp + hold:
        return peak_m_s, d1 + peak_m_s * (x - ramp)
    d2 = d1 + peak_m_s * hold
    y = x - ramp - hold
    if y < ramp:
        return peak_m_s - a * y, d2 + peak_m_s * y - 0.5 * a * y * y
    return 0.0, d2 + d1


@dataclass
class RunResult:
    stats: list[tuple[float, float]]  # (t, statistic)


def simulate(
    *,
    period_s: float,
    peak_m_s: float,
    onset_s: float,
    rng: random.Random,
    detector: PaperSlipDetector | DriftSlipDetector,
) -> list[tuple[float, float]]:
    """One run; returns (t, statistic) per poll where the detector has an output."""
    phase = rng.uniform(0.0, period_s)
    front0 = 0.21 + rng.uniform(0.0, PITCH_M)
    ripple_phase = rng.uniform(0.0, 2 * math.pi)
    belt_pos = 0.0
    out = []
    previous_t = 0.0
    for k in range(int(RUN_S / period_s)):
        t = phase + k * period_s
        # belt: 0.30 m/s with a +-2 % ripple at 1.5 Hz, integrated exactly
        dt = t - previous_t
        previous_t = t
        speed = BELT_M_S * (1 + 0.02 * math.sin(2 * math.pi * 1.5 * t + ripple_phase))
        belt_pos += speed * dt
        _, slip_m = relative_slip(t, onset_s, peak_m_s)
        front = front0 + belt_pos - slip_m
        lead_beam = measured_beam(
            min(BEAMS, math.floor((front + rng.gauss(0, JITTER_SIGMA_M)) / PITCH_M) + 1), rng
        )
        rear = front - LENGTH_M + rng.gauss(0, JITTER_SIGMA_M)
        trail_beam = measured_beam(max(1, math.ceil(rear / PITCH_M) + 1), rng)
        pair = decode_edge_pair(
            leading_beam=lead_beam,
            trailing_beam=trail_beam,
            beams=BEAMS,
            first_beam_m=0.0,
            pitch_m=PITCH_M,
        )
        speed_meas = round((speed + rng.gauss(0, SPEED_NOISE_M_S)) * 1000) / 1000
        pos_meas = round(belt_pos * 1e6) / 1e6
        if isinstance(detector, PaperSlipDetector):
            est = detector.update(
                now_s=t,
                leading_m=pair.leading_m,
                trailing_m=pair.trailing_m,
                belt_speed_m_s=speed_meas,
            )
        else:
            est = detector.update(
                now_s=t,
                leading_m=pair.leading_m,
                trailing_m=pair.trailing_m,
                belt_position_m=pos_meas,
                belt_speed_m_s=speed_meas,
                same_object=True,  # one object in view, as the controller knows it
            )
        if est.statistic is not None:
            out.append((t, est.statistic))
    return out


def floor_latency_s(*, threshold_m: float, peak_m_s: float, period_s: float) -> float:
    """Noise-free latency of a drift threshold: when the slip's own displacement reaches
    the threshold, plus on average half a poll until the next sample sees it."""
    t = 0.0
    while relative_slip(t, 0.0, peak_m_s)[1] < threshold_m and t < 5.0:
        t += 0.0005
    return t + 0.5 * period_s


def make(kind: str, period_s: float, threshold: float) -> PaperSlipDetector | DriftSlipDetector:
    if kind == "paper":
        return PaperSlipDetector(period_s=period_s, threshold_m_s=threshold, jump_m=0.03)
    return DriftSlipDetector(
        threshold_m=threshold,
        reference_samples=REFERENCE_SAMPLES,
        quantization_m=PITCH_M,  # the readings here are instantaneous: no hold spread
        smoothing_samples=SMOOTHING,
        jump_m=0.03,
    )


def no_slip_maxima(*, kind: str, period_s: float, runs: int, rng: random.Random) -> list[float]:
    """The largest statistic of each of ``runs`` runs without slip (the detector's
    threshold does not change its statistic)."""
    maxima = []
    for _ in range(runs):
        stats = simulate(
            period_s=period_s,
            peak_m_s=0.0,
            onset_s=99.0,
            rng=rng,
            detector=make(kind, period_s, 1e9),
        )
        maxima.append(max((s for _, s in stats), default=0.0))
    return maxima


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--runs", type=int, default=100, help="evaluation runs per cell")
    parser.add_argument("--tune-runs", type=int, default=300, help="no-slip tuning runs")
    parser.add_argument("--seed", type=int, default=1)
    args = parser.parse_args()
    started = time.monotonic()
    print(
        f"belt {BELT_M_S} m/s, LAH 120 x 5 mm, thresholds from {args.tune_runs} no-slip runs, "
        f"{args.runs} evaluation runs per cell, seed {args.seed}"
    )
    print(
        f"ours: drift detector, reference band of {REFERENCE_SAMPLES} polls, median {SMOOTHING}; "
        "latency = mean over detected runs (detected/runs)"
    )
    header = (
        f"{'t_s ms':>6} {'peak m/s':>8} | {'paper thr':>10} {'lat ms':>7} {'det':>6} "
        f"{'FA':>3} | {'ours thr':>8} {'lat ms':>7} {'floor':>5} {'det':>6} {'FA':>3} | "
        f"{'ratio':>6}"
    )
    print(header)
    all_met = True
    for period in PERIODS_S:
        thresholds: dict[str, float] = {}
        for kind in ("paper", "ours"):
            rng = random.Random(f"tune-{args.seed}-{period}-{kind}")
            worst = no_slip_maxima(kind=kind, period_s=period, runs=args.tune_runs, rng=rng)
            thresholds[kind] = max([0.0, *worst]) * 1.05
        false_no_slip = {}
        for kind in ("paper", "ours"):
            rng = random.Random(f"eval-noslip-{args.seed}-{period}-{kind}")
            maxima = no_slip_maxima(kind=kind, period_s=period, runs=args.runs, rng=rng)
            false_no_slip[kind] = sum(m > thresholds[kind] for m in maxima)
        for peak in PEAKS_M_S:
            cells = {}
            for kind in ("paper", "ours"):
                rng = random.Random(f"eval-slip-{args.seed}-{period}-{peak}-{kind}")
                latencies = []
                early = 0
                for _ in range(args.runs):
                    if time.monotonic() - started > WALL_CAP_S:
                        break
                    onset = rng.uniform(0.35, 0.55)
                    stats = simulate(
                        period_s=period,
                        peak_m_s=peak,
                        onset_s=onset,
                        rng=rng,
                        detector=make(kind, period, thresholds[kind]),
                    )
                    alarms = [t for t, s in stats if s > thresholds[kind]]
                    if alarms and alarms[0] < onset:
                        early += 1
                        continue
                    hits = [t for t in alarms if onset <= t <= onset + WINDOW_S]
                    if hits:
                        latencies.append(hits[0] - onset)
                cells[kind] = (latencies, early + false_no_slip[kind])
            p_lat, p_fa = cells["paper"]
            o_lat, o_fa = cells["ours"]
            p_mean = statistics.fmean(p_lat) if p_lat else math.inf
            o_mean = statistics.fmean(o_lat) if o_lat else math.inf
            if math.isinf(p_mean) and not math.isinf(o_mean):
                ratio_txt, met = "p n/d", True
            elif math.isinf(o_mean):
                ratio_txt, met = "o n/d", False
            else:
                ratio = o_mean / p_mean
                ratio_txt, met = f"{ratio:6.2f}", ratio <= 0.5
            all_met &= met
            p_unit = "m/s"
            # ours counts drift beyond the readings' quantization interval: on average
            # the slip must cover the threshold plus half a pitch
            floor = floor_latency_s(
                threshold_m=thresholds["ours"] + 0.5 * PITCH_M, peak_m_s=peak, period_s=period
            )
            print(
                f"{period * 1e3:6.0f} {peak:8.2f} | {thresholds['paper']:6.3f}{p_unit:>4} "
                f"{p_mean * 1e3:7.0f} {len(p_lat):3d}/{args.runs:<2d} {p_fa:3d} | "
                f"{thresholds['ours'] * 1e3:5.1f} mm {o_mean * 1e3:7.0f} {floor * 1e3:5.0f} "
                f"{len(o_lat):3d}/{args.runs:<2d} {o_fa:3d} | {ratio_txt:>6}"
            )
    print(
        "FA = false alarms (no-slip evaluation runs alarmed + slip runs alarmed before "
        "the onset); 'p n/d' = the paper detector never detected this slip, 'inf' latency"
    )
    print(
        "floor = noise-free latency of our threshold: the slip's own displacement reaching it "
        "plus half a pitch (the mean quantization slack) plus half a poll"
    )
    print(f"goal: ours <= 0.5 x paper latency in every cell: {'MET' if all_met else 'NOT MET'}")
    print(f"wall time {time.monotonic() - started:.1f} s")
    return 0


if __name__ == "__main__":
    sys.exit(main())
