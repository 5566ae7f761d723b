# yaml-language-server: $schema=../../docs/schemas/scenario.schema.json
# LAH1's leading-edge loop holds the value it had at 1.35 s while the first broiler rides
# on (stuck_signal without a value). Electrically in range; the edge stops moving while
# the belt moves and the object does not slip (its trailing edge moves with the belt):
# against the LAV's front it falls behind by the belt's travel, 12 mm a poll.
# The recovery is not asserted: the broiler comes to rest with its front beyond E_D,
# where its edges are no longer judged (it may be held at the drum), so the latched
# verdict holds until LAH1 reads nothing blocked (docs/controller.md, "Sensor
# checks").
name: stuck_signal
description: LAH1 leading stuck in range -> implausible edge, sensor fault and safe state
seed: 25
duration_s: 6.0
plant:
  objects:
    - {shape: broiler, length_m: 0.2, height_m: 0.18, x0_m: 0.9}
    - {shape: broiler, length_m: 0.2, height_m: 0.18, gap_m: 0.6}
    - {shape: broiler, length_m: 0.2, height_m: 0.18, gap_m: 0.6}
faults:
  - {kind: stuck_signal, signal: lah1_leading, at_s: 1.35, duration_s: 1.5}
expect:
  - kind: sensor_fault
    within_s: 0.4
    why: >-
      the stuck edge leaves the LAV's interval by the band (10 mm) plus its quantization
      (5 + about 12 mm) within three polls of belt travel, then three implausible polls in
      a row (120 ms): 0.24 s; margin for the poll phase and a loaded machine
  - kind: safe_state
    within_s: 0.4
    why: the safe state follows the implausible edge in the same poll
  - kind: no_false_slip_alarm
    why: one edge standing still while the other moves is not slip of a rigid object
  - kind: real_time
