# 5 % of all CAN frames lost at random for the whole run. Singulation must still meet
# its bounds: the controller's PDOs repeat every poll and the drives' TPDOs every 10 ms,
# so a lost frame costs at most one period; a lost trigger frame is re-sent with the
# next poll's frame (documented degradation: that trigger is up to one poll late).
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
      the documented degradation: a lost trigger frame is repeated with the next poll's
      frame, up to 40 ms late, 20 mm at 0.5 m/s, on top of the 5 mm the trigger meets
      without loss
  - kind: real_time
