"""Run in each worker process of the local cluster when it starts (a Dask preload:
``dask_setup``): the worker leaves the terminal's process group.

Ctrl-C at a terminal sends SIGINT to every process of its foreground group. Left there,
the workers and the controllers of the runs in flight would get it too: a controller
shuts down on SIGINT, and its run would end early and could be judged and kept as a
finished, failed run. In a group of its own a worker (and the controller it starts)
hears only the campaign, which cancels the runs in flight and closes the cluster: those
runs leave no marker, and ``--resume`` runs them again.
"""

from __future__ import annotations

import os
from typing import Any


def dask_setup(worker: Any) -> None:
    del worker
    os.setpgid(0, 0)
