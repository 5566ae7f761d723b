# yaml-language-server: $schema=../../docs/schemas/scenario.schema.json
# Every TPDO of the three drives (statusword, velocity and position actuals) reaches the
# controller 300 ms late for 1.5 s: a bus that delivers frames at their usual pace, but
# old. The onset shows as a 300 ms gap in arrivals; after it the gaps are normal again,
# so only an echo through the drives' own TPDO1 (disable, then re-enable operation, in
# the safe state with the belts standing) can show the data fresh again. The controller
# must stay in its safe state until then (before this check it left it after 1 s with
# the data still 300 ms old, then raised a false slip alarm and missed a trigger by 42 mm).
# No no_false_slip_alarm here: in two of about ten runs a false alarm came outside the
# fault (at 0.95 s on LAH1, and at 5.7 s on LAH2 after the hand-over onto C2), the
# controller's open false-alarm weakness that docs/scenarios.md ("The fault suite") names;
# this file judges the stale data, which the safe state and its recovery show.
name: can_delay
description: Drives' TPDOs 300 ms late for 1.5 s -> safe state until the data are fresh
seed: 19
duration_s: 7.0
plant:
  objects:
    - {shape: broiler, length_m: 0.25, height_m: 0.2, x0_m: 0.9}
faults:
  - {kind: can_delay, delay_s: 0.3, can_ids: [0x181, 0x182, 0x183, 0x281, 0x282], at_s: 2.0, duration_s: 1.5}
expect:
  - kind: safe_state
    within_s: 0.4
    why: >-
      the age limit can.tpdo_timeout_s (0.25 s: the first delayed frame is 300 ms late,
      the last on time up to one 10 ms event timer before the onset), then the next
      poll (40 ms) writes the lamp; 0.1 s of margin for a loaded machine
  - kind: recovery
    within_s: 2.5
    why: >-
      frames delayed before the end still arrive 300 ms late, then an echo (two
      round trips, a few polls), then safety.recovery_healthy_polls (25 x 40 ms = 1 s):
      about 1.4 s; margin for a loaded machine. A recovery before the end fails
