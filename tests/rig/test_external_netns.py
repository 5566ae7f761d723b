"""An external controller over the network: the production controller, started by the
test itself (not by the rig) in a network namespace of its own, reaches the rig's
gateway and CAN hub over a veth pair; Example 3 passes in real time, and every address
the gateway and the hub saw is the rig's or the namespace's.

The namespace, the veth pair and their /30 exist only inside this machine and only
while the test runs (removed in a ``finally``); it ends only the processes it started,
by their PIDs. It skips, saying why, where the machine cannot make a namespace (not
root, no ``ip``, no permission); CI runs as root and ci/setup installs iproute2.

Real time on a noisy 2-core machine: the scenario is scenarios/real_time/
example3_real_time.yaml, Example 3's line with the margins real time needs on this kind
of host, stated in the file (the paper's 5 mm trigger bound is Example 3's in virtual
time, which an external controller cannot run in); its own expectations decide.
"""

from __future__ import annotations

import json
import os
import shutil
import subprocess
import sys
from collections.abc import Iterator
from dataclasses import dataclass
from pathlib import Path

import pytest

from tests.rig.external_helpers import (
    ROOT,
    end,
    json_lines,
    peer_hosts,
    start_rig,
    wait_for_endpoints,
)

SCENARIO = ROOT / "scenarios" / "real_time" / "example3_real_time.yaml"
# The rig compiles the plan and builds nothing (the FMU is built by the session's
# fixture); 60 s covers its set-up on a loaded machine, usually 2-5 s.
SET_UP_TIMEOUT_S = 60.0
# 11 s of plant time in real time, then the evaluation and the report: about 25 s here
# beside other work; 240 s is the bound on a machine shared with the whole suite.
RUN_TIMEOUT_S = 240.0


@dataclass(frozen=True)
class Namespace:
    name: str
    rig_ip: str
    ns_ip: str


def _ip(*args: str) -> subprocess.CompletedProcess[str]:
    return subprocess.run(["ip", *args], capture_output=True, text=True, timeout=20, check=False)


@pytest.fixture
def namespace() -> Iterator[Namespace]:
    """A namespace and a veth pair: rig side 10.213.7.(4k+1)/30 here, the namespace side
    10.213.7.(4k+2)/30 inside it (k from this process's PID, so that two sessions on one
    machine do not share a /30). Removed at the end whatever happened."""
    if shutil.which("ip") is None:
        pytest.skip("no `ip` command (iproute2): cannot make a network namespace")
    if os.geteuid() != 0:
        pytest.skip("not root: creating a network namespace needs root (CI runs as root)")
    tag = os.getpid() % 60000
    k = os.getpid() % 63
    ns = Namespace(
        name=f"hilrig-ext-{tag}", rig_ip=f"10.213.7.{4 * k + 1}", ns_ip=f"10.213.7.{4 * k + 2}"
    )
    rig_if, ns_if = f"hxr{tag}", f"hxn{tag}"
    made = _ip("netns", "add", ns.name)
    if made.returncode != 0:
        pytest.skip(f"`ip netns add` failed here: {made.stderr.strip()}")
    try:
        steps = [
            ("link", "add", rig_if, "type", "veth", "peer", "name", ns_if),
            ("link", "set", ns_if, "netns", ns.name),
            ("addr", "add", f"{ns.rig_ip}/30", "dev", rig_if),
            ("link", "set", rig_if, "up"),
            ("-n", ns.name, "addr", "add", f"{ns.ns_ip}/30", "dev", ns_if),
            ("-n", ns.name, "link", "set", ns_if, "up"),
            ("-n", ns.name, "link", "set", "lo", "up"),
        ]
        for step in steps:
            done = _ip(*step)
            if done.returncode != 0:
                pytest.skip(f"`ip {' '.join(step)}` failed here: {done.stderr.strip()}")
        yield ns
    finally:
        _ip("link", "del", rig_if)  # takes its peer in the namespace with it
        _ip("netns", "del", ns.name)
        assert ns.name not in _ip("netns", "list").stdout
        assert _ip("link", "show", rig_if).returncode != 0


@pytest.mark.realtime
def test_example3_passes_against_a_controller_in_its_own_namespace(
    namespace: Namespace, fmu_path: Path, tmp_path: Path
) -> None:
    out = tmp_path / "run"
    rig = controller = None
    try:
        rig = start_rig(
            [
                str(SCENARIO),
                "--out",
                str(out),
                "--controller",
                "external",
                "--gateway-bind",
                f"{namespace.rig_ip}:0",
                "--hub-bind",
                f"{namespace.rig_ip}:0",
                "--wait-controller",
                "60",
            ],
            log=tmp_path / "rig.log",
        )
        wait_for_endpoints(out, rig, timeout_s=SET_UP_TIMEOUT_S)
        config = (out / "controller.yaml").read_text(encoding="utf-8")
        assert f"host: {namespace.rig_ip}" in config  # the rig's veth address, both endpoints
        with (tmp_path / "controller.log").open("wb") as log:
            # `ip netns exec` and `env` exec in place: the PID is the controller's
            controller = subprocess.Popen(
                [
                    "ip",
                    "netns",
                    "exec",
                    namespace.name,
                    "env",
                    f"PYTHONPATH={ROOT}",
                    sys.executable,
                    "-m",
                    "controller.main",
                    "--config",
                    str(out / "controller.yaml"),
                ],
                stdout=log,
                stderr=subprocess.STDOUT,
                stdin=subprocess.DEVNULL,
                cwd=ROOT,
            )
        code = rig.wait(timeout=RUN_TIMEOUT_S)
        rig_log = (tmp_path / "rig.log").read_text(encoding="utf-8", errors="replace")
        metrics = json.loads((out / "metrics.json").read_text(encoding="utf-8"))
        figures = {
            j["kind"]: {m["name"]: m["value"] for m in j["measurements"]}
            for j in metrics["expectations"]
        }
        print(json.dumps(figures, indent=1))
        assert code == 0, rig_log
        assert metrics["passed"]
        assert metrics["complete"]
        assert figures["all_presented"]["presented"] == 5
        # the controller's connection came from the namespace, found by its poll and write
        connections = [
            e for e in json_lines(out / "events.jsonl") if e["event"] == "controller_connection"
        ]
        assert connections
        assert all(str(e["client"]).startswith(f"{namespace.ns_ip}:") for e in connections)
        # no traffic left the machine: every peer is the rig's veth or the namespace's
        hosts = peer_hosts(out)
        assert hosts == {namespace.rig_ip, namespace.ns_ip}, hosts
    finally:
        end(controller)
        end(rig)
