"""`hilrig campaign`'s options: a dashboard only on loopback, --workers only for the local
cluster, --dry-run lists the runs and runs nothing; and the local cluster listens on
127.0.0.1 only, with no dashboard unless asked."""

from __future__ import annotations

import importlib
import json
import subprocess
import sys
import textwrap
from pathlib import Path

import pytest

cli_main = importlib.import_module("rig.cli.main")  # the package exports main() by that name
REPO = Path(__file__).resolve().parents[2]
SWEEP = REPO / "campaigns" / "example3_spacing.yaml"


def test_dashboard_elsewhere_than_loopback_is_refused(capsys: pytest.CaptureFixture[str]) -> None:
    code = cli_main.main(["campaign", str(SWEEP), "--dashboard", "0.0.0.0:8787", "--out", "x"])
    assert code == 2
    assert "the dashboard stays on loopback" in capsys.readouterr().err


def test_workers_are_for_the_local_cluster(capsys: pytest.CaptureFixture[str]) -> None:
    args = ["campaign", str(SWEEP), "--scheduler", "tcp://127.0.0.1:1", "--workers", "2"]
    assert cli_main.main(args) == 2
    assert "--workers and --dashboard are for the local cluster" in capsys.readouterr().err


def test_dry_run_lists_every_run_and_runs_nothing(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    code = cli_main.main(["campaign", str(SWEEP), "--dry-run", "--out", str(tmp_path / "o")])
    assert code == 0
    out = capsys.readouterr().out
    assert "8 run(s) compiled; nothing run (--dry-run)" in out
    assert "0007_example3_singulation: real time, seed 3" in out
    assert "spacing_scale=1.4, length_m=0.28" in out
    assert not (tmp_path / "o").exists()


def test_an_invalid_campaign_exits_2_with_its_line(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    bad = tmp_path / "bad.yaml"
    base = REPO / "scenarios" / "paper" / "example3_singulation.yaml"
    bad.write_text(f"name: b\nscenarios: [{base}]\nsweeep: []\n")
    assert cli_main.main(["campaign", str(bad)]) == 2
    assert f"{bad}:3: sweeep: Extra inputs are not permitted (did you mean 'sweep'?)" in (
        capsys.readouterr().err
    )


LISTENERS = textwrap.dedent(
    """
    import json, os, sys, psutil
    from rig.campaign.cluster import ClusterChoice, connect

    dashboard = sys.argv[1] if len(sys.argv) > 1 else None
    with connect(ClusterChoice(workers=2, dashboard=dashboard)) as client:
        client.wait_for_workers(n_workers=2, timeout=120)
        me = psutil.Process()
        pids = {me.pid} | {p.pid for p in me.children(recursive=True)}
        listening = sorted(
            {f"{c.laddr.ip}:{c.laddr.port}" for c in psutil.net_connections(kind="inet")
             if c.status == psutil.CONN_LISTEN and c.pid in pids}
        )
        info = client.scheduler_info()
        print(json.dumps({"listening": listening, "scheduler": info["address"],
                          "workers": sorted(info["workers"]),
                          "dashboard": client.dashboard_link if dashboard else None}))
    """
)


@pytest.mark.slow
@pytest.mark.parametrize("dashboard", [None, "127.0.0.1:0"])
def test_the_local_cluster_listens_on_loopback_only(dashboard: str | None) -> None:
    done = subprocess.run(
        [sys.executable, "-c", LISTENERS, *([dashboard] if dashboard else [])],
        capture_output=True,
        text=True,
        timeout=240,
        check=False,
    )
    assert done.returncode == 0, done.stderr
    found = json.loads(done.stdout.strip().splitlines()[-1])
    assert found["scheduler"].startswith("tcp://127.0.0.1:")
    assert len(found["workers"]) == 2
    assert all(w.startswith("tcp://127.0.0.1:") for w in found["workers"])
    # the scheduler, 2 nannies and 2 workers (+ the dashboard when asked), all on loopback
    assert len(found["listening"]) >= 5 + (dashboard is not None)
    assert all(addr.startswith("127.0.0.1:") for addr in found["listening"]), found
    if dashboard is None:
        assert found["dashboard"] is None
    else:
        assert "127.0.0.1" in found["dashboard"]
