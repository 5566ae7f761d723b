# yaml-language-server: $schema=../../docs/schemas/scenario.schema.json
# LAH1's leading-edge loop drifts by +0.5 mA/s (18.75 mm of apparent travel a second,
# in range for 4 s). Electrically invisible until the signal leaves the range; the
# controller compares the leading edge of an object riding C1 with where the LAV put the
# same object's front (both as offsets against C1's position), as for `offset.yaml`. A
# drift is seen once its displacement exceeds the band (10 mm) plus the quantization of
# both readings (5 mm LAH pitch, one poll of the belt's travel for the LAV: 12 mm at
# 0.3 m/s, 40 mm at 1 m/s while law 14 closes a gap), at an object that is judged: here
# the first broiler, whose LAV pass ends about 0.8 s after the drift's start, or the
# second (the first's margin is a few mm: a poll's phase decides). A drift that
# starts while an object is already past its judgement, or while the array is empty,
# is seen at the next judged object, or read as slip first (docs/controller.md,
# "Sensor checks", says which).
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
    within_s: 2.6
    why: >-
      the first broiler's LAV pass ends about 0.8 s after the drift's start, when the
      drift has moved the edge 15 mm, just about band + quantization: whether it is
      reported there (1.05 s in virtual time, three implausible polls of 120 ms) or only
      at the second broiler, 0.8 m behind (2.16 s, after the first was triggered with
      its edge displaced), turns on a poll's phase; the limit covers the second
      broiler, and a controller that never sees the drift fails it
  - kind: safe_state
    within_s: 2.6
    why: the safe state follows the implausible edge in the same poll
  - kind: no_false_slip_alarm
    why: >-
      both of the broiler's edges are in view from the LAV pass on, and a drift of one
      of them is not a motion of the object against the belt
  - kind: real_time
