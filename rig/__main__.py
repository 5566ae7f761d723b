"""``python -m rig``: the same as ``hilrig``."""

import sys

from rig.cli.main import main

sys.exit(main())
