"""Line arrays: the beams geometry says are blocked, measurement modes, analog scaling,
blanking, beam faults and the scan period. Expected beams are computed here from the
geometry, independently of line_array.c."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest

from tests.plant.conftest import run

LAH_X0, PITCH, N = 1.0, 0.005, 120
OUTS = (
    "lah1_leading_beam",
    "lah1_trailing_beam",
    "lah1_leading_mA",
    "lah1_trailing_mA",
    "lav_leading_beam",
    "lav_trailing_beam",
    "lav_leading_V",
    "lav_trailing_V",
)


def blocked_lah_beams(
    front: float, length: float, height: float, beam_height: float, shape: str
) -> list[int]:
    """Beams of LAH1 (beam i at LAH_X0 + (i-1) PITCH) whose line crosses the silhouette."""
    rear = front - length
    beams = []
    for i in range(1, N + 1):
        x = LAH_X0 + (i - 1) * PITCH
        u = x - rear
        if not 0 <= u <= length:
            continue
        top = height if shape == "box" else height * u / length
        if top >= beam_height:
            beams.append(i)
    return beams


def _static(
    fmu_path: Path,
    extra: dict[str, float | int],
    *,
    stop_time_s: float = 0.0,
    outputs: tuple[str, ...] = OUTS,
) -> np.ndarray:
    params: dict[str, float | int] = {
        "n_objects": 1,
        "lah1_scan_period_s": 0.001,
        "lav_scan_period_s": 0.001,
    }
    params.update(extra)
    return run(fmu_path, params, stop_time_s=stop_time_s, outputs=outputs)


@pytest.mark.parametrize("shape", ["box", "triangle"])
@pytest.mark.parametrize(
    "front",
    [
        0.9,  # upstream of the array: nothing blocked
        1.0123,  # entering: front inside, rear upstream of beam 1
        1.2,  # fully inside
        1.2525,  # front between two beams
        1.65,  # leaving: front beyond beam 120 (x = 1.595), rear inside
        1.9,  # past the array
    ],
)
def test_lah_beams_match_geometry(fmu_path: Path, shape: str, front: float) -> None:
    length, height, beam_h = 0.2, 0.1, 0.02
    data = _static(
        fmu_path,
        {
            "obj1_shape": 0 if shape == "box" else 1,
            "obj1_length_m": length,
            "obj1_height_m": height,
            "obj1_x0_m": front,
            "lah1_height_m": beam_h,
        },
    )
    blocked = blocked_lah_beams(front, length, height, beam_h, shape)
    lead = blocked[-1] if blocked else 0  # LBB: the downstream-most beam
    trail = blocked[0] if blocked else 0  # FBB: the upstream-most beam
    assert int(data["lah1_leading_beam"][0]) == lead
    assert int(data["lah1_trailing_beam"][0]) == trail
    # Banner scaling: 4 mA + 16 mA * b / N; nothing blocked -> minimum (4 mA)
    assert data["lah1_leading_mA"][0] == pytest.approx(4 + 16 * lead / N, abs=1e-12)
    assert data["lah1_trailing_mA"][0] == pytest.approx(4 + 16 * trail / N, abs=1e-12)


def test_modes_can_be_swapped(fmu_path: Path) -> None:
    data = _static(fmu_path, {"obj1_x0_m": 1.2, "lah1_leading_mode": 1, "lah1_trailing_mode": 2})
    blocked = blocked_lah_beams(1.2, 0.2, 0.1, 0.02, "box")
    assert int(data["lah1_leading_beam"][0]) == blocked[0]
    assert int(data["lah1_trailing_beam"][0]) == blocked[-1]


def test_total_and_middle_beam_modes(fmu_path: Path) -> None:
    data = _static(fmu_path, {"obj1_x0_m": 1.2, "lah1_leading_mode": 3, "lah1_trailing_mode": 10})
    blocked = blocked_lah_beams(1.2, 0.2, 0.1, 0.02, "box")
    assert int(data["lah1_leading_beam"][0]) == len(blocked)
    assert int(data["lah1_trailing_beam"][0]) == (blocked[0] + blocked[-1]) // 2


def test_lav_profile_of_a_box_and_a_triangle(fmu_path: Path) -> None:
    y0, pitch = 0.0025, 0.0025
    # the triangle (rear at 1.149 m) is cut 0.151 m from its rear by the LAV at x = 1.3:
    # its top there is 75.5 mm, clear of a beam boundary
    for shape, front, expected_top in ((0, 1.4, 0.1), (1, 1.349, 0.1 * 0.151 / 0.2)):
        data = _static(
            fmu_path,
            {"obj1_shape": shape, "obj1_x0_m": front, "obj1_length_m": 0.2, "obj1_height_m": 0.1},
        )
        # LAV at x = 1.3: beams at y0 + (i-1) pitch up to the silhouette's top there
        top_beam = math.floor((expected_top - y0) / pitch + 1e-9) + 1
        assert int(data["lav_leading_beam"][0]) == top_beam
        assert int(data["lav_trailing_beam"][0]) == 1
        assert data["lav_leading_V"][0] == pytest.approx(10.0 * top_beam / 128, abs=1e-12)


@pytest.mark.parametrize(("mode", "expected_mA"), [(0, 4.0), (1, 20.0)])
def test_nothing_blocked_value(fmu_path: Path, mode: int, expected_mA: float) -> None:
    data = _static(fmu_path, {"obj1_x0_m": 0.5, "lah1_nothing_blocked": mode})
    assert data["lah1_leading_mA"][0] == expected_mA
    assert int(data["lah1_leading_beam"][0]) == 0


def test_scaling_at_beam_1_and_beam_n(fmu_path: Path) -> None:
    # a 3 mm rod under beam 1 only, then under beam 120 only
    for x, beam in ((LAH_X0 + 0.001, 1), (LAH_X0 + 119 * PITCH + 0.001, 120)):
        data = _static(
            fmu_path,
            {"obj1_shape": 3, "obj1_length_m": 0.003, "obj1_height_m": 0.05, "obj1_x0_m": x},
        )
        assert int(data["lah1_leading_beam"][0]) == beam
        assert int(data["lah1_trailing_beam"][0]) == beam
        assert data["lah1_leading_mA"][0] == pytest.approx(4 + 16 * beam / N, abs=1e-12)
        if beam == N:
            assert data["lah1_leading_mA"][0] == pytest.approx(20.0)  # full scale


def test_hold_keeps_the_last_measurement(fmu_path: Path) -> None:
    # The belt runs backwards, so the object leaves over beam 1: a hold then reads beam
    # 1 (4.13 mA), where "maximum" (mode 1) would read 20 mA.
    params = {
        "n_objects": 1,
        "obj1_x0_m": 1.3,
        "c1_initial_speed_m_s": -1.0,
        "lah1_nothing_blocked": 2,
        "lah1_scan_period_s": 0.001,
    }
    data = run(
        fmu_path,
        params,
        stop_time_s=1.0,
        outputs=("lah1_leading_mA", "lah1_trailing_mA", "lah1_leading_beam"),
        inputs={"c1_speed_cmd_m_s": -1.0},
    )
    assert int(data["lah1_leading_beam"][-1]) == 0  # the object has left the array
    assert data["lah1_leading_mA"][-1] == pytest.approx(4 + 16 * 1 / N)  # held at beam 1
    assert data["lah1_trailing_mA"][-1] == pytest.approx(4 + 16 * 1 / N)


def test_blanking_and_stuck_beams(fmu_path: Path) -> None:
    covered = blocked_lah_beams(1.2, 0.2, 0.1, 0.02, "box")
    base = {"obj1_x0_m": 1.2, "lah1_blank_first": 30, "lah1_blank_last": 120}
    blocked = [b for b in covered if b < 30]
    assert covered[-1] >= 30  # the blanked beams would be blocked
    data = _static(fmu_path, base)
    assert int(data["lah1_leading_beam"][0]) == blocked[-1]
    params = {"n_objects": 1, "obj1_x0_m": 0.5, "lah1_scan_period_s": 0.001}
    data = run(
        fmu_path,
        params,
        stop_time_s=0.01,
        outputs=("lah1_leading_beam", "lah1_trailing_beam"),
        inputs={"lah1_stuck_blocked_beam": 7},
    )
    assert int(data["lah1_leading_beam"][-1]) == 7
    assert int(data["lah1_trailing_beam"][-1]) == 7
    data = run(
        fmu_path,
        {"n_objects": 1, "obj1_x0_m": 1.2, "lah1_scan_period_s": 0.001},
        stop_time_s=0.01,
        outputs=("lah1_leading_beam",),
        inputs={"lah1_stuck_made_beam": covered[-1]},
    )
    assert int(data["lah1_leading_beam"][-1]) == covered[-1] - 1


def test_outputs_hold_between_scans(fmu_path: Path) -> None:
    params = {
        "n_objects": 1,
        "obj1_x0_m": 1.2,
        "c1_initial_speed_m_s": 0.5,
        "lah1_scan_period_s": 0.02,
    }
    data = run(
        fmu_path,
        params,
        stop_time_s=0.2,
        outputs=("lah1_leading_beam",),
        inputs={"c1_speed_cmd_m_s": 0.5},
    )
    beams = data["lah1_leading_beam"].astype(int)
    changes = data["time_s"][1:][np.diff(beams) != 0]
    # 0.5 m/s moves 10 mm (2 beams) per 20 ms scan: changes only at scan instants
    np.testing.assert_allclose(np.mod(changes + 1e-9, 0.02), 0.0, atol=1e-6)
    assert len(changes) >= 8
