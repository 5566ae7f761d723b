"""Conveyor C1 against the closed form of its first-order model (9)."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from tests.plant.conftest import run


def test_c1_step_response_matches_first_order_closed_form(fmu_path: Path) -> None:
    tau_s, u = 0.25, 1.2
    data = run(
        fmu_path,
        {"c1_tau_s": tau_s, "n_objects": 0},
        stop_time_s=1.5,
        outputs=("c1_speed_m_s", "c1_position_m", "c1_accel_m_s2"),
        inputs={"c1_speed_cmd_m_s": u},
    )
    t = data["time_s"]
    expected_v = u * (1.0 - np.exp(-t / tau_s))
    expected_x = u * (t - tau_s * (1.0 - np.exp(-t / tau_s)))
    # The FMU integrates (9) exactly for a held command: only rounding remains (1e-9).
    np.testing.assert_allclose(data["c1_speed_m_s"], expected_v, atol=1e-9)
    np.testing.assert_allclose(data["c1_position_m"], expected_x, atol=1e-9)
    np.testing.assert_allclose(data["c1_accel_m_s2"], (u - expected_v) / tau_s, atol=1e-8)
    # one time constant: 63.2 % of the step
    assert abs(data["c1_speed_m_s"][250] / u - (1 - np.exp(-1))) < 1e-9


def test_tau_is_a_parameter(fmu_path: Path) -> None:
    data = run(
        fmu_path,
        {"c1_tau_s": 0.1, "c1_initial_speed_m_s": 0.3, "n_objects": 0},
        stop_time_s=0.1,
        outputs=("c1_speed_m_s",),
        inputs={"c1_speed_cmd_m_s": 0.0},
    )
    assert abs(data["c1_speed_m_s"][-1] - 0.3 * np.exp(-1.0)) < 1e-9


def test_c2_follows_its_own_command(fmu_path: Path) -> None:
    data = run(
        fmu_path,
        {"c2_tau_s": 0.5, "n_objects": 0},
        stop_time_s=0.5,
        outputs=("c2_speed_m_s", "c1_speed_m_s"),
        inputs={"c2_speed_cmd_m_s": 1.0},
    )
    assert abs(data["c2_speed_m_s"][-1] - (1 - np.exp(-1.0))) < 1e-9
    assert np.all(data["c1_speed_m_s"] == 0.0)
