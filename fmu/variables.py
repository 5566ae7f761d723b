"""The one declaration of the plant FMU's variables.

Everything else is generated from ``VARIABLES``: the C header ``model_variables.h``
(value references, start values, names for log messages) and ``modelDescription.xml``.
Nothing about a variable is typed by hand in a second place.

Value references are dense per type: Reals from 0, Integers from ``INTEGER_BASE``,
Booleans from ``BOOLEAN_BASE``, so the C side indexes one array per type. Variables
declared ``per="object"`` expand to ``obj1_...`` .. ``obj8_...`` and ``per="array"`` to
``lah1_...``, ``lah2_...``, ``lav_...``, each group contiguous so that C can address
object k as ``R_OBJ1_FRONT_M + k``.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Literal

MAX_OBJECTS = 8
ARRAYS = ("lah1", "lah2", "lav")
INTEGER_BASE = 1000
BOOLEAN_BASE = 2000

VarType = Literal["Real", "Integer", "Boolean"]
Causality = Literal["parameter", "input", "output"]
Per = Literal["object", "array"]

# Shape codes of obj<k>_shape; documented in docs/plant.md.
SHAPES = {"box": 0, "triangle": 1, "broiler": 2, "rod": 3}
# Banner measurement-mode codes (EZ-ARRAY manual numbering) supported by line_array.c.
MEASUREMENT_MODES = {"FBB": 1, "LBB": 2, "TBB": 3, "MBB": 10}
# What an analog output shows when nothing is blocked.
NOTHING_BLOCKED = {"minimum": 0, "maximum": 1, "hold": 2}
SURFACES = {"c1": 0, "platform": 1}


@dataclass(frozen=True, kw_only=True)
class Var:
    """One declared variable (before per-object / per-array expansion).

    ``name`` uses ``{k}`` for the object number (1-based) or ``{a}`` for the array name.
    ``start`` may be a dict from array name to start value for per-array variables.
    """

    name: str
    type: VarType
    causality: Causality
    start: float | int | bool | dict[str, float | int]
    unit: str = ""
    description: str = ""
    per: Per | None = None


@dataclass(frozen=True, kw_only=True)
class ScalarVariable:
    """One expanded variable as it appears in modelDescription.xml."""

    name: str
    type: VarType
    causality: Causality
    start: float | int | bool
    unit: str
    description: str
    value_reference: int
    group: str  # the declared name, e.g. "obj{k}_front_m"
    index: int  # 0-based object/array index within its group, 0 for scalars


def _r(
    name: str,
    causality: Causality,
    start: float | dict[str, float | int],
    unit: str,
    description: str,
    /,
    *,
    per: Per | None = None,
) -> Var:
    return Var(
        name=name,
        type="Real",
        causality=causality,
        start=start,
        unit=unit,
        description=description,
        per=per,
    )


def _i(
    name: str,
    causality: Causality,
    start: int | dict[str, float | int],
    description: str,
    per: Per | None = None,
) -> Var:
    return Var(
        name=name,
        type="Integer",
        causality=causality,
        start=start,
        description=description,
        per=per,
    )


def _b(
    name: str, causality: Causality, start: bool, description: str, per: Per | None = None
) -> Var:
    return Var(
        name=name,
        type="Boolean",
        causality=causality,
        start=start,
        description=description,
        per=per,
    )


P: Causality = "parameter"
IN: Causality = "input"
OUT: Causality = "output"

VARIABLES: tuple[Var, ...] = (
    # --- solver
    _r("step_internal_s", P, 1e-3, "s", "Fixed internal integration step (at most 1 ms)"),
    # --- conveyors (9): tau dv/dt + v = u
    _i("surface", P, 0, "Surface under the objects: 0 conveyor C1, 1 spring platform"),
    _r("c1_tau_s", P, 0.25, "s", "C1 first-order time constant tau of (9)"),
    _r("c1_initial_speed_m_s", P, 0.0, "m/s", "C1 belt speed at t = 0"),
    _r("c1_end_m", P, 3.0, "m", "x of the C1 discharge end = singulator drum centreline"),
    _r("c2_tau_s", P, 0.25, "s", "C2 first-order time constant"),
    _r("c2_initial_speed_m_s", P, 0.0, "m/s", "C2 belt speed at t = 0"),
    _r("c2_entry_m", P, 3.2, "m", "x where a transferred object's rear lands on C2"),
    _r(
        "c2_end_m",
        P,
        0.0,
        "m",
        "x where C2 ends: an object whose rear passes it has left the modelled length and "
        "its slot is free for the next (0: C2 has no end)",
    ),
    _r("gravity_m_s2", P, 9.81, "m/s2", "Gravitational acceleration g"),
    _r("c1_speed_cmd_m_s", IN, 0.0, "m/s", "C1 speed command u(t)"),
    _r("c2_speed_cmd_m_s", IN, 0.0, "m/s", "C2 speed command u(t)"),
    _r("c1_speed_m_s", OUT, 0.0, "m/s", "Truth: C1 belt speed"),
    _r("c1_position_m", OUT, 0.0, "m", "Truth: C1 belt travel since t = 0"),
    _r("c1_accel_m_s2", OUT, 0.0, "m/s2", "Truth: C1 belt acceleration"),
    _r("c2_speed_m_s", OUT, 0.0, "m/s", "Truth: C2 belt speed"),
    _r("c2_position_m", OUT, 0.0, "m", "Truth: C2 belt travel since t = 0"),
    # --- spring platform of Example 2 (10), Table V defaults
    _r("platform_mass_kg", P, 2.1945, "kg", "Platform mass m_p (Table V)"),
    _r("platform_damping_N_s_m", P, 2.9317, "N.s/m", "Bearing damping c (Table V)"),
    _r("platform_spring_N_m", P, 267.0, "N/m", "Stiffness k of EACH of the two springs"),
    _r("platform_x0_m", P, 0.0, "m", "Initial platform displacement x0"),
    _r("platform_position_m", OUT, 0.0, "m", "Truth: platform displacement x"),
    _r("platform_speed_m_s", OUT, 0.0, "m/s", "Truth: platform velocity"),
    _r("platform_accel_m_s2", OUT, 0.0, "m/s2", "Truth: platform acceleration"),
    # --- singulator drum
    _i("singulator_fingers", P, 4, "Finger sets on the drum (one transfer per finger pitch)"),
    _r(
        "singulator_reach_m",
        P,
        0.06,
        "m",
        "Transfer zone: a finger takes an object whose "
        "front is within this distance upstream of the drum centreline",
    ),
    _r("singulator_initial_angle_rad", P, 0.0, "rad", "Drum angle at t = 0"),
    _r("singulator_speed_cmd_rad_s", IN, 0.0, "rad/s", "Drum speed command"),
    _r("singulator_angle_rad", OUT, 0.0, "rad", "Truth: drum angle"),
    _i("singulator_transfers", OUT, 0, "Truth: objects moved from C1 to C2 so far"),
    # --- objects
    _i("n_objects", P, 1, "Number of objects in use (0..8)"),
    _i(
        "obj{k}_shape",
        P,
        0,
        "Side profile: 0 box, 1 right triangle, 2 broiler, 3 rod",
        per="object",
    ),
    _r("obj{k}_length_m", P, 0.2, "m", "Length along the belt", per="object"),
    _r("obj{k}_height_m", P, 0.1, "m", "Height above the surface", per="object"),
    _r("obj{k}_x0_m", P, 0.0, "m", "Initial front (downstream-most) position", per="object"),
    _r(
        "obj{k}_y0_m",
        P,
        0.0,
        "m",
        "Bottom of the silhouette above the surface; negative: under it (rods under the platform)",
        per="object",
    ),
    _r("obj{k}_mass_kg", P, 1.5, "kg", "Mass (loads the platform)", per="object"),
    _r("obj{k}_mu_s", P, 0.6, "1", "Static friction coefficient", per="object"),
    _r("obj{k}_mu_k", P, 0.5, "1", "Kinetic friction coefficient", per="object"),
    _r(
        "obj{k}_walk_speed_m_s",
        IN,
        0.0,
        "m/s",
        "Voluntary walking speed relative to the surface (live objects)",
        per="object",
    ),
    # --- slot reuse (docs/plant.md "Slots"): the next object of a stream, placed in a
    # free slot when obj{k}_place counts up by one
    _i(
        "obj{k}_place",
        IN,
        0,
        "Slot reuse: count up by one to place the next object (obj{k}_next_*) in this free slot",
        per="object",
    ),
    _i("obj{k}_next_shape", IN, 2, "Next object: shape code (as obj{k}_shape)", per="object"),
    _r("obj{k}_next_length_m", IN, 0.25, "m", "Next object: length", per="object"),
    _r("obj{k}_next_height_m", IN, 0.2, "m", "Next object: height", per="object"),
    _r("obj{k}_next_mass_kg", IN, 2.0, "kg", "Next object: mass", per="object"),
    _r("obj{k}_next_mu_s", IN, 0.6, "1", "Next object: static friction coefficient", per="object"),
    _r("obj{k}_next_mu_k", IN, 0.5, "1", "Next object: kinetic friction coefficient", per="object"),
    _r(
        "obj{k}_next_x0_m",
        IN,
        0.0,
        "m",
        "Next object: front position where it is placed (upstream of every line array)",
        per="object",
    ),
    _b(
        "obj{k}_in_use",
        OUT,
        False,
        "Truth: the slot holds an object within the modelled length",
        per="object",
    ),
    _i("obj{k}_placed", OUT, 0, "Truth: objects placed in this slot since t = 0", per="object"),
    _r("obj{k}_front_m", OUT, 0.0, "m", "Truth: downstream-most point", per="object"),
    _r("obj{k}_rear_m", OUT, 0.0, "m", "Truth: upstream-most point", per="object"),
    _r("obj{k}_speed_m_s", OUT, 0.0, "m/s", "Truth: object speed", per="object"),
    _b("obj{k}_slipping", OUT, False, "Truth: sliding on its surface", per="object"),
    _b("obj{k}_on_c2", OUT, False, "Truth: transferred onto C2", per="object"),
    _b("obj{k}_held", OUT, False, "Truth: held against the drum at the C1 end", per="object"),
    # --- line arrays (Banner EZ-ARRAY LAH1/LAH2, MINI-ARRAY LAV)
    _i("{a}_beams", P, {"lah1": 120, "lah2": 120, "lav": 128}, "Number of beams N", per="array"),
    _r(
        "{a}_pitch_m",
        P,
        {"lah1": 0.005, "lah2": 0.005, "lav": 0.0025},
        "m",
        "Beam pitch d",
        per="array",
    ),
    _r(
        "{a}_x_m",
        P,
        {"lah1": 1.0, "lah2": 1.7, "lav": 1.3},
        "m",
        "LAH: x of beam 1 (beams run downstream); LAV: x of the array",
        per="array",
    ),
    _r(
        "{a}_height_m",
        P,
        {"lah1": 0.02, "lah2": 0.02, "lav": 0.0025},
        "m",
        "LAH: beam height above the surface; LAV: height of beam 1",
        per="array",
    ),
    _r(
        "{a}_scan_period_s",
        P,
        {"lah1": 0.005, "lah2": 0.005, "lav": 0.007},
        "s",
        "Time between scans; outputs hold between scans",
        per="array",
    ),
    _r("{a}_scan_phase_s", P, 0.0, "s", "Time of the first scan", per="array"),
    _i(
        "{a}_leading_mode",
        P,
        2,
        "Measurement mode of the leading output (1 FBB, 2 LBB, 3 TBB, 10 MBB)",
        per="array",
    ),
    _i("{a}_trailing_mode", P, 1, "Measurement mode of the trailing output", per="array"),
    _i("{a}_blank_first", P, 0, "First blanked beam (0 = no blanking)", per="array"),
    _i("{a}_blank_last", P, 0, "Last blanked beam", per="array"),
    _r(
        "{a}_out_zero",
        P,
        {"lah1": 4.0, "lah2": 4.0, "lav": 0.0},
        "",
        "Analog signal for beam number 0 (mA or V); signal = zero + (full-zero)*b/N",
        per="array",
    ),
    _r(
        "{a}_out_full",
        P,
        {"lah1": 20.0, "lah2": 20.0, "lav": 10.0},
        "",
        "Analog signal for beam number N (mA or V)",
        per="array",
    ),
    _i(
        "{a}_nothing_blocked",
        P,
        0,
        "Output when nothing is blocked: 0 minimum, 1 maximum, 2 hold",
        per="array",
    ),
    _i(
        "{a}_stuck_blocked_beam",
        IN,
        0,
        "Fault: this beam always reads blocked (0 = none)",
        per="array",
    ),
    _i("{a}_stuck_made_beam", IN, 0, "Fault: this beam always reads made (0 = none)", per="array"),
    _i(
        "{a}_leading_beam", OUT, 0, "Measured leading-output beam number (0 = nothing)", per="array"
    ),
    _i(
        "{a}_trailing_beam",
        OUT,
        0,
        "Measured trailing-output beam number (0 = nothing)",
        per="array",
    ),
    _r("lah1_leading_mA", OUT, 4.0, "mA", "LAH1 leading-edge analog output"),
    _r("lah1_trailing_mA", OUT, 4.0, "mA", "LAH1 trailing-edge analog output"),
    _r("lah2_leading_mA", OUT, 4.0, "mA", "LAH2 leading-edge analog output"),
    _r("lah2_trailing_mA", OUT, 4.0, "mA", "LAH2 trailing-edge analog output"),
    _r("lav_leading_V", OUT, 0.0, "V", "LAV leading-edge analog output"),
    _r("lav_trailing_V", OUT, 0.0, "V", "LAV trailing-edge analog output"),
)


def _instances(var: Var) -> list[tuple[str, float | int | bool, int]]:
    if var.per == "object":
        start = var.start
        assert not isinstance(start, dict)
        return [(var.name.format(k=k + 1), start, k) for k in range(MAX_OBJECTS)]
    if var.per == "array":
        out: list[tuple[str, float | int | bool, int]] = []
        for index, array in enumerate(ARRAYS):
            start = var.start[array] if isinstance(var.start, dict) else var.start
            out.append((var.name.format(a=array), start, index))
        return out
    assert not isinstance(var.start, dict)
    return [(var.name, var.start, 0)]


def expand() -> list[ScalarVariable]:
    """All scalar variables with their value references, in declaration order per type."""
    bases: dict[VarType, int] = {"Real": 0, "Integer": INTEGER_BASE, "Boolean": BOOLEAN_BASE}
    counters = dict(bases)
    result: list[ScalarVariable] = []
    for var in VARIABLES:
        for name, start, index in _instances(var):
            result.append(
                ScalarVariable(
                    name=name,
                    type=var.type,
                    causality=var.causality,
                    start=start,
                    unit=var.unit,
                    description=var.description,
                    value_reference=counters[var.type],
                    group=var.name,
                    index=index,
                )
            )
            counters[var.type] += 1
    names = [v.name for v in result]
    duplicates = {n for n in names if names.count(n) > 1}
    if duplicates:
        raise ValueError(f"duplicate FMU variable names: {sorted(duplicates)}")
    return result
