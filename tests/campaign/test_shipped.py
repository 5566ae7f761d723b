"""The shipped campaigns compile, keep their sizes, and faults_monte_carlo runs: its
expectations pass on the shipped controller (their schema and first line are held by
tests/rig/test_cli.py with the other shipped YAML files)."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import pyarrow.parquet as pq
import pytest

from rig.campaign.expand import compile_campaign
from rig.plan.scenario import TimeMode

CAMPAIGNS = Path(__file__).resolve().parents[2] / "campaigns"


def test_example3_spacing_is_a_small_sweep_of_example3() -> None:
    compiled = compile_campaign(CAMPAIGNS / "example3_spacing.yaml")
    assert len(compiled.runs) <= 8
    assert {r.base for r in compiled.runs} == {"example3_singulation"}
    scales = sorted({r.params["spacing_scale"] for r in compiled.runs})
    lengths = sorted({r.params["length_m"] for r in compiled.runs})
    assert len(scales) * len(lengths) == len(compiled.runs)
    paper_gaps = [0.152, 0.305, 0.457, 0.203]  # Example 3's, scenarios/paper/
    for run in compiled.runs:
        objects = run.plan.scenario.plant.objects
        gaps = [o.gap_m for o in objects[1:]]
        assert gaps == pytest.approx([g * run.params["spacing_scale"] for g in paper_gaps])
        assert {o.length_m for o in objects} == {run.params["length_m"]}


def test_faults_monte_carlo_fits_ci_and_draws_several_kinds() -> None:
    compiled = compile_campaign(CAMPAIGNS / "faults_monte_carlo.yaml")
    assert len(compiled.runs) <= 8
    assert all(r.plan.time is TimeMode.VIRTUAL for r in compiled.runs)
    assert len({r.base for r in compiled.runs}) >= 4
    for run in compiled.runs:
        shift = run.params["onset_shift_s"]
        assert -0.5 <= shift <= 0.25
        assert run.plan.faults[0].at_s == pytest.approx(2.0 + shift)  # each file's is 2.0 s


@pytest.mark.slow
@pytest.mark.timeout(600)
def test_faults_monte_carlo_runs_and_passes(tmp_path: Path) -> None:
    out = tmp_path / "mc"
    mc = CAMPAIGNS / "faults_monte_carlo.yaml"
    done = subprocess.run(
        [sys.executable, "-m", "rig.cli", "campaign", str(mc), f"--out={out}", "--workers=2"],
        capture_output=True,
        text=True,
        timeout=600,
        check=False,
    )
    assert done.returncode == 0, done.stdout + done.stderr
    rows = pq.read_table(out / "campaign.parquet").to_pylist()
    assert len(rows) == len(compile_campaign(mc).runs)
    assert all(r["status"] == "finished" and r["passed"] for r in rows)
    for row in rows:
        metrics = json.loads((out / row["run_id"] / "metrics.json").read_text())
        assert row["safe_state.latency"] == next(
            m["value"]
            for e in metrics["expectations"]
            if e["kind"] == "safe_state"
            for m in e["measurements"]
            if m["name"] == "latency"
        )


def test_poll_phase_sweeps_every_phase_of_a_poll_for_each_scenario() -> None:
    compiled = compile_campaign(CAMPAIGNS / "poll_phase.yaml")
    bases = {r.base for r in compiled.runs}
    assert len(bases) >= 3
    assert all(r.plan.time is TimeMode.VIRTUAL for r in compiled.runs)
    for base in bases:
        runs = [r for r in compiled.runs if r.base == base]
        ticks = sorted(r.plan.scenario.virtual_time.origin_delay_ticks for r in runs)
        # 20 ticks of 2 ms: one 40 ms poll period of the controller, every phase once
        assert ticks == list(range(20))
        assert all(
            r.plan.scenario.virtual_time.origin_delay_ticks == r.params["phase_ticks"] for r in runs
        )
