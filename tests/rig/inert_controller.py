"""A controller that never reacts: it polls the gateway every period, keeps its running
lamp on, enables the drives and runs both conveyors at their nominal speeds, whatever
it reads; on SIGTERM it stops the conveyors and clears its outputs, as the production
controller's shutdown does.

The rig's tests run it in place of the production controller to show that no fault
scenario passes a controller that does nothing about the fault (its shutdown at the end
of the run included). It is built from the production controller's own adapters, so
that it speaks to the rig exactly as the real one does.

``python -m tests.rig.inert_controller --config CONTROLLER.yaml``
"""

from __future__ import annotations

import argparse
import contextlib
import signal
import sys
import threading
from types import FrameType

from controller.clock import make_clock
from controller.config import load_config
from controller.drives import DriveBus
from controller.errors import ControllerError
from controller.modbus_io import GatewayClient


def main(argv: list[str]) -> int:
    parser = argparse.ArgumentParser()
    parser.add_argument("--config", required=True)
    args = parser.parse_args(argv)
    config = load_config(args.config)
    clock = make_clock(config.clock)  # served in virtual time, like the real one's
    stop = threading.Event()

    def on_stop(signum: int, frame: FrameType | None) -> None:
        del signum, frame
        stop.set()

    signal.signal(signal.SIGTERM, on_stop)
    gateway = GatewayClient(gateway=config.gateway, station=config.station, clock=clock)
    drives = DriveBus(config=config.can, singulation=config.singulation, clock=clock)
    drives.open()
    drives.start()
    speeds = {
        "c1_speed_m_s": config.singulation.c1_speed_m_s,
        "c2_speed_m_s": config.singulation.c2_speed_m_s,
    }
    lamp = 1 << config.station.running_bit
    period_s = config.gateway.poll_period_s
    next_s = clock.now_s()
    while not stop.is_set():
        now_s = clock.now_s()
        with contextlib.suppress(ControllerError):  # it does not care
            gateway.read_inputs(now_s=now_s)
            gateway.write_outputs(now_s=now_s, word=lamp)
        drives.command_speeds(**speeds)
        next_s += period_s
        clock.sleep_until(next_s, stop)
    drives.command_speeds(c1_speed_m_s=0.0, c2_speed_m_s=0.0)
    with contextlib.suppress(ControllerError):
        gateway.write_outputs(now_s=clock.now_s(), word=0)
    drives.close()
    gateway.close()
    clock.close()
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
