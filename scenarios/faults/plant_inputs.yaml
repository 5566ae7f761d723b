# yaml-language-server: $schema=../../docs/schemas/scenario.schema.json
# A plant input set by a fault for a while and put back at its end: the second broiler
# walks backwards (0.1 m/s against the belt) for 1 s from t = 1 s, set through the plant's
# input obj2_walk_speed_m_s. Its motion relative to the belt is real and is not slip:
# the controller owes no false alarm and must track it, which the trigger shows. The
# input is put back to 0 at the fault's end (the same file without duration_s, a walker
# that never stops, measured a false alarm and a trigger p95 of 12 mm, and fails).
name: plant_inputs
description: A plant input set for 1 s and put back -> no false alarm, every bird presented
seed: 23
duration_s: 8.0
plant:
  objects:
    - {shape: broiler, length_m: 0.25, height_m: 0.2, x0_m: 0.9}
    - {shape: broiler, length_m: 0.25, height_m: 0.2, gap_m: 0.6}
    - {shape: broiler, length_m: 0.25, height_m: 0.2, gap_m: 0.6}
faults:
  - {kind: plant_inputs, values: {obj2_walk_speed_m_s: -0.1}, at_s: 1.0, duration_s: 1.0}
expect:
  - kind: no_false_slip_alarm
    why: no object slips in truth; an alarm while the walker walks is counted as false
  - kind: all_presented
    count: 3
    why: the walker too (at 0.1 m/s against a 0.3 m/s belt it still moves on)
  - kind: trigger_error
    p95_m: 0.01
    why: two LAH pitches; the walker's speed changes twice while it is tracked
  - kind: real_time
