"""Config: plant.yaml validates, bad configs name file/line/field, endpoints-only diff."""

from __future__ import annotations

from pathlib import Path

import pytest
from pydantic import BaseModel

from controller.config import (
    PACKAGED_PLANT_CONFIG,
    ClockConfig,
    ClockKind,
    ControllerConfig,
    endpoint_free,
    load_config,
    parse_config,
    with_endpoints,
)
from controller.errors import ConfigError


def test_plant_yaml_is_the_real_plant() -> None:
    cfg = load_config(PACKAGED_PLANT_CONFIG)
    assert cfg.gateway.host == "192.168.1.254"
    assert cfg.gateway.port == 502
    assert (cfg.can.interface, cfg.can.channel) == ("socketcan", "can0")
    assert cfg.gateway.poll_period_s == 0.040
    assert (cfg.sensors.lah1.beams, cfg.sensors.lah1.pitch_m) == (120, 0.005)
    assert (cfg.sensors.lav.beams, cfg.sensors.lav.pitch_m) == (128, 0.0025)
    assert cfg.station.input_words() == 10
    assert cfg.station.output_register == 0x0800


def line_of(text: str, needle: str) -> int:
    return next(i for i, line in enumerate(text.splitlines(), start=1) if needle in line)


def test_bad_field_is_reported_with_file_line_and_field(tmp_path: Path) -> None:
    text = PACKAGED_PLANT_CONFIG.read_text().replace("cycle_s: 1.0", "cycle_s: -1.0")
    path = tmp_path / "bad.yaml"
    path.write_text(text)
    with pytest.raises(ConfigError) as info:
        load_config(path)
    message = str(info.value)
    assert f"{path}:{line_of(text, 'cycle_s: -1.0')}: singulation.cycle_s:" in message


def test_nested_flow_mapping_field_and_unknown_keys() -> None:
    text = PACKAGED_PLANT_CONFIG.read_text().replace(
        "signal_range: 0-10V,  data_format: 16bit-standard}\n  lav_trailing",
        "signal_range: 0-11V,  data_format: 16bit-standard}\n  lav_trailing",
    )
    text = text.replace("  beta: 2 ", "  betta: 2\n  beta: 2 ")
    with pytest.raises(ConfigError) as info:
        parse_config(text, source="plant-copy.yaml")
    message = str(info.value)
    assert f"plant-copy.yaml:{line_of(text, '0-11V')}: station.lav_leading.signal_range:" in message
    assert f"plant-copy.yaml:{line_of(text, 'betta')}: sensors.betta:" in message


def test_missing_section_and_yaml_syntax_errors() -> None:
    with pytest.raises(ConfigError, match=r"x.yaml:1: can: Field required"):
        parse_config("gateway: {host: 127.0.0.1}\n", source="x.yaml")
    with pytest.raises(ConfigError, match=r"y.yaml:2: YAML syntax error"):
        parse_config("gateway:\n\thost: x\n", source="y.yaml")
    with pytest.raises(ConfigError, match="cannot read"):
        load_config("/nonexistent/controller.yaml")


def test_cross_field_rules() -> None:
    text = PACKAGED_PLANT_CONFIG.read_text().replace("c2_node_id: 2", "c2_node_id: 1")
    with pytest.raises(ConfigError, match="node ids must be distinct"):
        parse_config(text, source="ids.yaml")
    text = PACKAGED_PLANT_CONFIG.read_text().replace("running_bit: 2", "running_bit: 0")
    with pytest.raises(ConfigError, match="output bits"):
        parse_config(text, source="bits.yaml")


def test_rig_variant_differs_from_plant_only_in_endpoints() -> None:
    plant = load_config(PACKAGED_PLANT_CONFIG)
    rig = with_endpoints(
        plant,
        gateway_host="127.0.0.1",
        gateway_port=15020,
        can_interface="socketcand",
        can_channel="can0",
    )
    assert rig.gateway.host == "127.0.0.1"
    assert rig.can.interface == "socketcand"
    assert endpoint_free(rig) == endpoint_free(plant)
    # and the endpoint-free form does see any other difference
    other = with_endpoints(
        plant,
        gateway_host="127.0.0.1",
        gateway_port=15020,
        can_interface="socketcand",
        can_channel="can0",
    ).model_copy(update={"slip": plant.slip.model_copy(update={"drift_threshold_m": 0.02})})
    assert endpoint_free(other) != endpoint_free(plant)
    full_plant, full_rig = plant.model_dump(mode="json"), rig.model_dump(mode="json")
    differing = {
        (section, key)
        for section in full_plant
        for key in full_plant[section]
        if full_plant[section][key] != full_rig[section][key]
    }
    assert differing == {
        ("gateway", "host"),
        ("gateway", "port"),
        ("can", "interface"),
        ("can", "bitrate"),
    }


def _leaf_paths(model: type[BaseModel], prefix: str = "") -> list[str]:
    paths = []
    for name, info in model.model_fields.items():
        annotation = info.annotation
        if isinstance(annotation, type) and issubclass(annotation, BaseModel):
            paths += _leaf_paths(annotation, f"{prefix}{name}.")
        else:
            paths.append(prefix + name)
    return paths


def test_every_config_field_is_documented() -> None:
    doc = (Path(__file__).resolve().parents[2] / "docs" / "controller.md").read_text()
    missing = []
    for path in _leaf_paths(ControllerConfig):
        parts = path.split(".")
        # the six station channels share one row; LAH2 shares LAH1's rows
        if parts[0] == "station" and len(parts) == 3:
            parts[1] = "lah1_leading"
        if parts[:2] == ["sensors", "lah2"]:
            parts[1] = "lah1"
        if f"`{'.'.join(parts)}`" not in doc:
            missing.append(path)
    assert missing == []


def test_clock_defaults_to_monotonic() -> None:
    cfg = load_config(PACKAGED_PLANT_CONFIG)
    assert cfg.clock.kind is ClockKind.MONOTONIC
    assert cfg.clock.port is None


def test_a_served_clock_without_port_names_file_and_line(tmp_path: Path) -> None:
    text = PACKAGED_PLANT_CONFIG.read_text() + "clock:\n  kind: served\n  host: 127.0.0.1\n"
    path = tmp_path / "served.yaml"
    path.write_text(text)
    with pytest.raises(ConfigError) as info:
        load_config(path)
    message = str(info.value)
    assert f"{path}:{line_of(text, 'clock:')}: clock:" in message
    assert "kind served needs port" in message


def test_a_served_clock_with_its_port_is_valid() -> None:
    text = PACKAGED_PLANT_CONFIG.read_text() + "clock: {kind: served, port: 40123}\n"
    cfg = parse_config(text, source="served.yaml")
    assert (cfg.clock.kind, cfg.clock.host, cfg.clock.port) == (
        ClockKind.SERVED,
        "127.0.0.1",
        40123,
    )


def test_the_clock_is_an_endpoint_section() -> None:
    plant = load_config(PACKAGED_PLANT_CONFIG)
    served = ClockConfig(kind=ClockKind.SERVED, port=40123)
    rig = with_endpoints(
        plant,
        gateway_host="127.0.0.1",
        gateway_port=15020,
        can_interface="socketcand",
        can_channel="can0",
        clock=served,
    )
    assert rig.clock == served
    assert "clock" not in endpoint_free(rig)
    assert endpoint_free(rig) == endpoint_free(plant)
    # None keeps the config's clock
    again = with_endpoints(
        rig,
        gateway_host="127.0.0.1",
        gateway_port=15021,
        can_interface="socketcand",
        can_channel="can0",
    )
    assert again.clock == served
