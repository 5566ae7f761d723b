# yaml-language-server: $schema=../../docs/schemas/scenario.schema.json
# A wire break on LAH1's leading-edge channel (slot 1 ch0, 4-20 mA): the loop current
# drops to 0 mA, below the module's 3 mA wire-break limit. The controller must raise
# the sensor fault (do1) and go to the safe state within two polls.
name: wire_break_lah1
description: Wire break on LAH1 leading -> sensor fault and safe state within two polls
seed: 11
duration_s: 5.0
plant:
  objects:
    - {shape: broiler, length_m: 0.25, height_m: 0.2, x0_m: 0.9}
    - {shape: broiler, length_m: 0.25, height_m: 0.2, gap_m: 0.6}
faults:
  - {kind: wire_break, signal: lah1_leading, at_s: 2.0, duration_s: 1.5}
expect:
  - kind: sensor_fault
    within_s: 0.12
    why: >-
      two polls (80 ms) after the first poll that can see it; the 20 Hz filter takes
      11 ms to bring 12 mA under 3 mA, and the fault may start just after a poll: 2 x 40
      + 11 + up to 29 ms of poll phase = 120 ms
  - kind: safe_state
    within_s: 0.12
    why: the same two polls; the safe state follows the sensor fault in the same poll
  - kind: recovery
    within_s: 2.0
    why: the documented 25 healthy polls (1 s) after the wire is mended, plus the drives' re-enable
  - kind: real_time
