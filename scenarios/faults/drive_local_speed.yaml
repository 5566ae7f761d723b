# yaml-language-server: $schema=../../docs/schemas/scenario.schema.json
# The C1 drive runs at 1.6 m/s for 1.5 s whatever it is told (a drive switched to local
# mode: an operator's jog), while the controller commands at most about 0.9 m/s (after
# the broiler's trigger, the fastest from which a bird first seen at the LAV could still
# be slowed: docs/controller.md "Holding the cycle"; at 0.8 m/s the fault hid inside
# that command's band for half a second). The velocity actual leaves the tracking band
# at once; after drives.tracking_fault_s out of band it
# is a drive fault (drive-tracking). Once the drive follows again (in the safe state:
# to 0), the controller recovers.
name: drive_local_speed
description: C1 at a speed far from its command -> drive-tracking safe state, recovery
seed: 21
duration_s: 7.0
plant:
  objects:
    - {shape: broiler, length_m: 0.25, height_m: 0.2, x0_m: 0.9}
faults:
  - {kind: drive_local_speed, node: 1, speed_m_s: 1.6, at_s: 2.0, duration_s: 1.5}
expect:
  - kind: safe_state
    within_s: 0.7
    why: >-
      the belt leaves the band (max(20 mm/s, 10 %) around what law (14)'s commands of
      the last drives.tracking_window_s, 0.12 s, imply) within about 0.15 s through its
      0.25 s lag, then drives.tracking_fault_s (0.2 s) out of band, a poll (40 ms) and
      the TPDO's age (10 ms): about 0.4 s; margin for a loaded machine
  - kind: recovery
    within_s: 3.0
    why: >-
      the belt coasts from 1.6 m/s to within 20 mm/s of 0 through its 0.25 s lag
      (0.25 ln 80 = 1.1 s), then 25 healthy polls (1 s): about 2.1 s; margin for a
      loaded machine
