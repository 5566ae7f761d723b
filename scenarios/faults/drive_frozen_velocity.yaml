# yaml-language-server: $schema=../../docs/schemas/scenario.schema.json
# The C1 drive's velocity actual (0x606C) stops updating for 2 s while the belt goes on
# moving (its position actual 0x6064 still does): law (14) changes C1's speed as the
# broilers approach E_D, so the frozen value soon disagrees with the position's rate and
# with what the command implies: drive-tracking.
name: drive_frozen_velocity
description: C1 velocity actual frozen while the belt moves -> drive-tracking safe state
seed: 22
duration_s: 7.0
plant:
  objects:
    - {shape: broiler, length_m: 0.25, height_m: 0.2, x0_m: 0.9}
    - {shape: broiler, length_m: 0.25, height_m: 0.2, gap_m: 0.6}
    - {shape: broiler, length_m: 0.25, height_m: 0.2, gap_m: 0.6}
faults:
  - {kind: drive_frozen_velocity, node: 1, at_s: 2.0, duration_s: 2.0}
expect:
  - kind: safe_state
    within_s: 1.0
    why: >-
      the frozen value disagrees with the position's rate (band max(20 mm/s, 10 %) plus
      half the speed's change over drives.tracking_window_s, 0.12 s) once law (14) has
      moved C1's speed past the band, here within about 0.35 s; then
      drives.tracking_fault_s (0.2 s) and a poll (40 ms); margin for a loaded machine
  - kind: recovery
    within_s: 3.0
    why: >-
      the velocity actual updates again at once: one agreement window (0.12 s) and 25
      healthy polls (1 s); margin for a loaded machine
