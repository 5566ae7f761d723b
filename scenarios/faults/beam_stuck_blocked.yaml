# yaml-language-server: $schema=../../docs/schemas/scenario.schema.json
# LAH1's beam 40 stuck blocked (a dirty lens): with nothing in view the array reports
# a one-beam object that never moves. Documented degradation: the trailing output is
# stuck at beam 40 while an object passes over it; the leading edge, which the trigger
# uses, stays right downstream of it. No false slip alarm, every object presented.
name: beam_stuck_blocked
description: A stuck-blocked LAH1 beam -> no false slip alarm, singulation carries on
seed: 13
duration_s: 7.0
plant:
  objects:
    - {shape: broiler, length_m: 0.25, height_m: 0.2, x0_m: 0.9}
    - {shape: broiler, length_m: 0.25, height_m: 0.2, gap_m: 0.6}
    - {shape: broiler, length_m: 0.25, height_m: 0.2, gap_m: 0.6}
faults:
  - {kind: beam_stuck_blocked, array: lah1, beam: 40, at_s: 0.0}
expect:
  - kind: no_false_slip_alarm
  - kind: all_presented
    count: 3
  - kind: real_time
