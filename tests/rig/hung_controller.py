"""A controller that hangs in virtual time: its clock says hello to the rig's time
service and then it spins without ever asking for time again (a busy loop), as a
controller stuck in a computation would. Bounded: it gives up by itself after 60 s of
wall time, should nobody end it.

``python -m tests.rig.hung_controller --config CONTROLLER.yaml``
"""

from __future__ import annotations

import argparse
import json
import os
import socket
import sys
import time

import yaml


def main(argv: list[str]) -> int:
    parser = argparse.ArgumentParser()
    parser.add_argument("--config", required=True)
    args = parser.parse_args(argv)
    with open(args.config, encoding="utf-8") as file:
        clock = yaml.safe_load(file)["clock"]
    sock = socket.create_connection((clock["host"], clock["port"]))
    stream = sock.makefile("rwb")
    stream.write(json.dumps({"op": "hello", "pid": os.getpid()}).encode() + b"\n")
    stream.flush()
    stream.readline()  # the first `time`
    stream.write(b'{"op": "ack", "counts": {}}\n')
    stream.flush()
    give_up_at = time.monotonic() + 60.0
    while time.monotonic() < give_up_at:  # never asks for time again
        pass
    return 1


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
