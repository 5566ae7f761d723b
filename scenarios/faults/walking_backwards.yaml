# yaml-language-server: $schema=../../docs/schemas/scenario.schema.json
# A broiler walks backwards on the belt (0.1 m/s against the belt's travel, for 1 s)
# while two others ride still. Its motion relative to the belt is real and is not slip:
# the alarm must not fire for the others; its own motion must be tracked, which the
# trigger shows: every object, the walker included, presented on target.
name: walking_backwards
description: A broiler walking backwards -> no false alarm on the others, its motion tracked
seed: 19
duration_s: 8.0
plant:
  objects:
    - {shape: broiler, length_m: 0.25, height_m: 0.2, x0_m: 0.9}
    - {shape: broiler, length_m: 0.25, height_m: 0.2, gap_m: 0.6,
       walk: [{at_s: 1.0, speed_m_s: -0.1}, {at_s: 2.0, speed_m_s: 0.0}]}
    - {shape: broiler, length_m: 0.25, height_m: 0.2, gap_m: 0.6}
expect:
  - kind: no_false_slip_alarm
    why: no object slips in truth; an alarm while the walker walks is counted as false
  - kind: all_presented
    count: 3
  - kind: trigger_error
    p95_m: 0.01
    why: two LAH pitches; the walker's speed changes twice while it is tracked
  - kind: real_time
