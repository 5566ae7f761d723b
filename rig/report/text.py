"""Judgements as text for people: the console table, the report's verdict table and
junit.xml messages all format through here (metrics.json keeps the numbers)."""

from __future__ import annotations

from rig.evaluate.measurements import Judgement, Measurement

# What a person reads each expectation kind as.
REQUIREMENTS = {
    "rig_real_time": "rig kept real time",
    "run_complete": "run complete",
    "run_set_up": "run set up",
    "slip_detected": "slip detected",
    "no_false_slip_alarm": "no false slip alarm",
    "trigger_error": "trigger error",
    "cycle_time": "cycle time",
    "all_presented": "objects presented",
    "safe_state": "safe state reached",
    "sensor_fault": "sensor fault raised",
    "recovery": "recovered",
    "real_time": "real time",
    "profile_error": "profile error (Fig. 4)",
    "platform_identified": "platform identified",
    "campaign_complete": "every run judged",
}
# Display units: seconds as ms and metres as mm (the scale of the figures here).
DISPLAY = {"s": ("ms", 1e3), "m": ("mm", 1e3), "1": ("", 1.0)}


def requirement(j: Judgement) -> str:
    return REQUIREMENTS.get(j.kind, j.kind.replace("_", " "))


def quantity(value: float | None, unit: str) -> str:
    if value is None:
        return "n/a"
    shown, scale = DISPLAY.get(unit, (unit, 1.0))
    text = f"{value * scale:.3g}"
    return f"{text} {shown}".rstrip()


def _name(m: Measurement) -> str:
    return m.name.replace("_", " ")


def measured(j: Judgement) -> str:
    """The measured values, e.g. ``triggers 5, abs error p95 2.83 mm``."""
    text = ", ".join(f"{_name(m)} {quantity(m.value, m.unit)}" for m in j.measurements)
    return f"{text} ({j.note})" if j.note else text


def limit(m: Measurement) -> str:
    parts = []
    if m.low is not None:
        parts.append(f">= {quantity(m.low, m.unit)}")
    if m.above is not None:
        parts.append(f"> {quantity(m.above, m.unit)}")
    if m.high is not None:
        parts.append(f"<= {quantity(m.high, m.unit)}")
    return " and ".join(parts) or "measured"


def limits(j: Judgement) -> str:
    """The limits, e.g. ``triggers >= 1; abs error p95 <= 5 mm``."""
    return "; ".join(f"{_name(m)} {limit(m)}" for m in j.measurements)


def line(j: Judgement, *, width: int = 0) -> str:
    mark = "PASS" if j.passed else "FAIL"
    return f"  {mark}  {requirement(j):<{width}}  {measured(j)}  (limit {limits(j)})"


def failure_message(judgements: list[Judgement]) -> str:
    """What failed, one clause per failed judgement (junit.xml, the suite summary)."""
    return "; ".join(
        f"{requirement(j)}: {measured(j)} (limit {limits(j)})" for j in judgements if not j.passed
    )


def table(name: str, passed: bool, judgements: list[Judgement], *, error: str | None) -> str:
    """The console's summary of one run."""
    lines = [f"scenario {name}: {'PASS' if passed else 'FAIL'}"]
    if error:
        lines.append(f"  error: {error}")
    width = max((len(requirement(j)) for j in judgements), default=10)
    lines += [line(j, width=width) for j in judgements]
    return "\n".join(lines)
