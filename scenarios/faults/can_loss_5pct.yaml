# yaml-language-server: $schema=../../docs/schemas/scenario.schema.json
# 5 % of all CAN frames lost at random for the whole run. Singulation must still meet
# its bounds: the controller's PDOs repeat every poll and the drives' TPDOs every 10 ms,
# so a lost frame costs at most one period; a trigger the drum does not acknowledge
# within 4 ms is sent again, twice at most, then with the next poll's frame (documented
# degradation: that trigger is 4-8 ms late, one poll late if all three are lost).
name: can_loss_5pct
description: 5 % CAN frame loss -> singulation within its bounds
seed: 16
duration_s: 8.0
plant:
  objects:
    - {shape: broiler, length_m: 0.25, height_m: 0.2, x0_m: 0.9}
    - {shape: broiler, length_m: 0.25, height_m: 0.2, gap_m: 0.6}
    - {shape: broiler, length_m: 0.25, height_m: 0.2, gap_m: 0.6}
faults:
  - {kind: can_drop, rate: 0.05, at_s: 0.0}
expect:
  - kind: all_presented
    count: 3
  - kind: no_false_slip_alarm
  - kind: trigger_error
    max_m: 0.025
    why: >-
      the documented degradation: an unacknowledged trigger is repeated after 4 ms, at
      most twice, so up to about 10 ms late (the acknowledge may be lost too): 17 mm at
      the 1.66 m/s C1 reaches in catch-up here, on top of the 5 mm the trigger meets
      without loss. (Repeated with the next poll only, it was 26 ms late and 40 mm off
      once.) Measured over eight runs beside a busy loop: max 1.4-9.7 mm.
  - kind: real_time
