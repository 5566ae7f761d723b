# yaml-language-server: $schema=../../docs/schemas/scenario.schema.json
# The gateway keeps answering with the input image it had at 1.2 s (freeze_inputs),
# while the first broiler rides C1 under LAH1. The image of a riding edge changes at
# every poll (the 20 Hz filter is still settling between beam crossings), so a word-for-
# word repeat while an untriggered object's edge is in view and C1 runs above
# sensor_checks.stale_min_speed_m_s is stale: the controller holds its edges back at
# the first repeat (no slip alarm from edges that stand still) and goes to the safe
# state once the image has not changed for sensor_checks.stale_after_s (0.2 s).
name: freeze_inputs
description: Frozen input image while a broiler rides LAH1 -> safe state (stale inputs), no false slip alarm, recovery
seed: 21
duration_s: 6.0
plant:
  objects:
    - {shape: broiler, length_m: 0.25, height_m: 0.2, x0_m: 0.9}
    - {shape: broiler, length_m: 0.25, height_m: 0.2, gap_m: 0.6}
faults:
  - {kind: freeze_inputs, at_s: 1.2, duration_s: 1.5}
expect:
  - kind: safe_state
    within_s: 0.35
    why: >-
      the first repeated image is read by the first poll after the freeze (up to 40 ms),
      it has been unchanged since the poll before (stale_after_s = 0.2 s counts from
      there), the lamp is written in that poll: 0.28 s at most; 70 ms margin for a loaded
      machine
  - kind: no_false_slip_alarm
    why: edges that stand still in a repeated image are not slip; they are held back from the first repeat
  - kind: recovery
    within_s: 2.0
    why: >-
      the first poll after the freeze reads a changed image (40 ms), then 25 healthy
      polls (1 s) and the drives' re-enable; 0.9 s margin for a loaded machine
  - kind: real_time
