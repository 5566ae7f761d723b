"""The HIL rig: runs the unchanged controller against the emulated plant and reports."""
