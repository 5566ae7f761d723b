"""A campaign file compiled into its runs: the product of its axes, the random draws,
the fault cases, and errors that name the campaign file's line and field."""

from __future__ import annotations

from pathlib import Path
from typing import Any

import pytest
import yaml

from rig.campaign.expand import PathError, assign, compile_campaign
from rig.plan.yaml_source import YamlValidationError

REPO = Path(__file__).resolve().parents[2]
SMOKE = REPO / "tests" / "rig" / "data" / "smoke.yaml"
EXAMPLE3 = REPO / "scenarios" / "paper" / "example3_singulation.yaml"


def campaign(tmp_path: Path, text: str) -> Path:
    path = tmp_path / "c.yaml"
    path.write_text(text, encoding="utf-8")
    return path


def test_sweep_is_the_product_of_its_axes_with_scale_and_selectors(tmp_path: Path) -> None:
    path = campaign(
        tmp_path,
        f"""name: c
scenarios: [{EXAMPLE3}]
sweep:
  - {{name: k, field: "plant.objects[1:].gap_m", op: scale, values: [0.5, 2.0]}}
  - {{field: "plant.objects[*].length_m", range: {{start: 0.2, stop: 0.3, step: 0.05}}}}
""",
    )
    compiled = compile_campaign(path)
    assert len(compiled.runs) == 2 * 3
    assert [r.run_id for r in compiled.runs][:2] == [
        "0000_example3_singulation",
        "0001_example3_singulation",
    ]
    paper_gaps = [0.152, 0.305, 0.457, 0.203]  # the file's gaps (Example 3)
    first = compiled.runs[0].plan.scenario.plant.objects
    assert [o.gap_m for o in first[1:]] == pytest.approx([g * 0.5 for g in paper_gaps])
    assert first[0].x0_m == 0.996
    assert first[0].gap_m is None
    assert [r.params["plant.objects[*].length_m"] for r in compiled.runs[:3]] == [0.2, 0.25, 0.3]
    assert {o.length_m for o in compiled.runs[2].plan.scenario.plant.objects} == {0.3}
    last = compiled.runs[-1]
    assert last.params == {
        "scenario": "example3_singulation",
        "k": 2.0,
        "plant.objects[*].length_m": 0.3,
    }
    assert last.plan.name == last.run_id
    # every run differs, so every digest does
    assert len({r.digest for r in compiled.runs}) == 6


def test_random_axes_repeat_with_the_seed_and_differ_without(tmp_path: Path) -> None:
    text = f"""name: c
scenarios: [{SMOKE}]
random:
  samples: 5
  seed: 7
  axes:
    - {{name: x0, field: "plant.objects[0].x0_m", uniform: {{low: 0.8, high: 0.95}}}}
    - {{name: seed, field: seed, integers: {{low: 0, high: 3}}}}
    - {{name: shape, field: "plant.objects[0].shape", choice: [box, rod]}}
"""
    path = campaign(tmp_path, text)
    one = compile_campaign(path)
    two = compile_campaign(path)
    assert [r.params for r in one.runs] == [r.params for r in two.runs]
    x0 = [r.params["x0"] for r in one.runs]
    assert all(0.8 <= x <= 0.95 for x in x0)
    assert len(set(x0)) == 5
    assert [r.plan.scenario.plant.objects[0].x0_m for r in one.runs] == x0
    assert all(r.params["seed"] in {0, 1, 2, 3} for r in one.runs)
    assert [r.plan.scenario.seed for r in one.runs] == [r.params["seed"] for r in one.runs]
    assert {r.plan.scenario.plant.objects[0].shape for r in one.runs} <= {"box", "rod"}
    other = compile_campaign(path, seed=8)
    assert [r.params["x0"] for r in other.runs] != x0
    assert len(compile_campaign(path, samples=2).runs) == 2


def test_fault_axes_are_kinds_times_onsets_times_durations(tmp_path: Path) -> None:
    path = campaign(
        tmp_path,
        f"""name: c
scenarios: [{SMOKE}]
faults:
  kinds:
    - {{kind: modbus_delay, delay_s: 0.2}}
    - {{kind: wire_break, signal: lah1_leading}}
  at_s: [1.0, 2.0]
  duration_s: [0.5, null]
""",
    )
    runs = compile_campaign(path).runs
    assert len(runs) == 2 * 2 * 2
    faults = [r.plan.faults for r in runs]
    assert all(len(f) == 1 for f in faults)
    assert [(f[0].kind, f[0].at_s, f[0].duration_s) for f in faults] == [
        ("modbus_delay", 1.0, 0.5),
        ("modbus_delay", 1.0, None),
        ("modbus_delay", 2.0, 0.5),
        ("modbus_delay", 2.0, None),
        ("wire_break", 1.0, 0.5),
        ("wire_break", 1.0, None),
        ("wire_break", 2.0, 0.5),
        ("wire_break", 2.0, None),
    ]
    assert runs[0].params["fault.kind"] == "modbus_delay"


def test_pick_scenario_draws_a_base_per_sample(tmp_path: Path) -> None:
    faults = REPO / "scenarios" / "faults"
    path = campaign(
        tmp_path,
        f"""name: c
scenarios: ["{faults}/modbus_*.yaml"]
random:
  samples: 12
  seed: 1
  pick_scenario: true
  axes:
    - {{name: shift, field: "faults[*].at_s", op: add, uniform: {{low: -0.5, high: 0.5}}}}
""",
    )
    runs = compile_campaign(path).runs
    assert len(runs) == 12
    bases = {r.base for r in runs}
    assert len(bases) > 1
    assert all(b.startswith("modbus_") for b in bases)
    delay = next(r for r in runs if r.base == "modbus_delay")
    # modbus_delay.yaml starts its fault at 2.0 s
    assert delay.plan.faults[0].at_s == pytest.approx(2.0 + delay.params["shift"])


def test_assign_refuses_what_the_data_lacks() -> None:
    data: dict[str, Any] = {"plant": {"objects": [{"x0_m": 1.0, "gap_m": None}]}}
    with pytest.raises(PathError, match=r"has 1 items, no \[3\]"):
        assign(data, "plant.objects[3].x0_m", op="set", value=1)
    with pytest.raises(PathError, match="no number to scale"):
        assign(data, "plant.objects[0].gap_m", op="scale", value=2)
    with pytest.raises(PathError, match="selects no item"):
        assign(data, "plant.objects[1:].gap_m", op="set", value=2)
    assert assign(data, "controller.singulation.cycle_s", op="set", value=1.2) == 1
    assert data["controller"] == {"singulation": {"cycle_s": 1.2}}


def _error(tmp_path: Path, text: str) -> str:
    with pytest.raises(YamlValidationError) as caught:
        compile_campaign(campaign(tmp_path, text))
    return str(caught.value)


def test_errors_name_the_campaign_file_line_and_field(tmp_path: Path) -> None:
    head = f"name: c\nscenarios: [{SMOKE}]\n"
    # an unknown key, with the closest names
    text = _error(tmp_path, head + "sweep:\n  - {field: seed, valeus: [1, 2]}\n")
    assert f"{tmp_path / 'c.yaml'}:4: sweep[0].valeus: Extra inputs are not permitted" in text
    assert "did you mean 'values'" in text
    # a value the scenario refuses: the axis's line, the run, the scenario field
    text = _error(
        tmp_path, head + "sweep:\n  - field: plant.objects[0].mu_k\n    values: [0.5, -1]\n"
    )
    assert ":4: sweep[0]: plant.objects[0].mu_k: Input should be greater than or equal to 0" in text
    assert "run 0001_smoke" in text
    # a path the scenario does not have
    text = _error(tmp_path, head + "sweep:\n  - {field: 'plant.objects[2].x0_m', values: [1]}\n")
    assert ":4: sweep[0]: plant.objects[2].x0_m: plant.objects has 1 items, no [2]" in text
    # a typo in a scenario field name, with the scenario's closest names
    text = _error(tmp_path, head + "sweep:\n  - {field: duraton_s, values: [1]}\n")
    assert "duraton_s: Extra inputs are not permitted (did you mean 'duration_s'?)" in text
    # an expectation no run asks for
    text = _error(
        tmp_path,
        head + "expect:\n  - {kind: pass_rate, expectation: slip_detected, min_fraction: 0.99}\n",
    )
    assert ":4: expect[0]: no run of the campaign judges 'slip_detected'" in text
    # an unknown fault kind, a missing scenario file, too many runs
    text = _error(tmp_path, head + "faults: {kinds: [{kind: wire_brake}], at_s: [1]}\n")
    assert ":3: faults: Value error, kinds[0].kind: 'wire_brake' is not a fault kind" in text
    text = _error(tmp_path, "name: c\nscenarios: [nowhere.yaml]\n")
    assert ":2: scenarios[0]: no scenario file" in text
    text = _error(tmp_path, head + "max_runs: 2\nsweep:\n  - {field: seed, values: [1, 2, 3]}\n")
    assert "plans 3 runs, more than max_runs = 2" in text


def test_a_scenario_with_variants_gives_a_base_per_variant(tmp_path: Path) -> None:
    data = yaml.safe_load(SMOKE.read_text())
    data["variants"] = [{"name": "a"}, {"name": "b", "seed": 5}]
    (tmp_path / "v.yaml").write_text(yaml.safe_dump(data))
    runs = compile_campaign(campaign(tmp_path, "name: c\nscenarios: [v.yaml]\n")).runs
    assert [r.run_id for r in runs] == ["0000_smoke_a", "0001_smoke_b"]
    assert [r.plan.scenario.seed for r in runs] == [0, 5]


def test_an_external_controller_is_refused(tmp_path: Path) -> None:
    # each run starts the rig's own controller: a campaign cannot wait for a cabinet's
    text = _error(
        tmp_path,
        f"name: c\nscenarios: [{SMOKE}]\nsweep:\n  - {{field: controller, values: [external]}}\n",
    )
    assert ":4: sweep[0]: controller: external cannot run in a campaign" in text
