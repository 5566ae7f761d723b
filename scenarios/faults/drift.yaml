# yaml-language-server: $schema=../../docs/schemas/scenario.schema.json
# LAH1's leading-edge loop drifts by +0.5 mA/s (18.75 mm of apparent travel a second,
# in range for 4 s). Electrically invisible until the signal leaves the range; the
# controller compares the leading edge of an object riding C1 with where the LAV put the
# same object's front (both as offsets against C1's position), as for `offset.yaml`. A
# drift is seen once its displacement exceeds the band (10 mm) plus the quantization of
# both readings (5 mm LAH pitch, one poll of the belt's travel for the LAV: 12 mm at
# 0.3 m/s, 40 mm at 1 m/s while law 14 closes a gap), at an object that is judged: here
# the first broiler, whose LAV pass ends about 0.8 s after the drift's start (its
# margin is a few mm: a poll's phase decides). A drifting leading loop with the array
# empty between two broilers reads as an edge standing in the first beams while C1
# runs: the entry-edge check calls that implausible (docs/controller.md, "Sensor
# checks"), and it is not read as slip.
name: drift
description: LAH1 leading edge drifting at 0.5 mA/s -> implausible edge, sensor fault and safe state
seed: 25
duration_s: 7.0
plant:
  objects:
    - {shape: broiler, length_m: 0.2, height_m: 0.18, x0_m: 0.9}
    - {shape: broiler, length_m: 0.2, height_m: 0.18, gap_m: 0.6}
    - {shape: broiler, length_m: 0.2, height_m: 0.18, gap_m: 0.6}
faults:
  - {kind: drift, signal: lah1_leading, rate_per_s: 0.5, at_s: 0.5, duration_s: 4.0}
expect:
  - kind: sensor_fault
    within_s: 2.0
    why: >-
      the entry-edge check sees the drifted leading loop standing in LAH1's first beams
      between the first two broilers (1.55-1.60 s after the drift's start at 17 of the 20
      phases of the polls, campaigns/poll_phase.yaml), or the LAV check at the first
      broiler (1.01-1.05 s at the other 3); 0.4 s (ten polls) of margin. A controller
      that sees the drift only at the second broiler (2.16 s) or never fails it
  - kind: safe_state
    within_s: 2.0
    why: the safe state follows the implausible edge in the same poll
  - kind: no_false_slip_alarm
    why: >-
      both of the broiler's edges are in view from the LAV pass on, and a drift of one
      of them is not a motion of the object against the belt
  - kind: real_time
