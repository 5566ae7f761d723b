# yaml-language-server: $schema=../../docs/schemas/scenario.schema.json
# +1 mA on LAH1's leading-edge loop (in range: 7.5 beams, 37.5 mm: the trigger would
# fire 37 mm early). Electrically invisible; the controller compares the leading edge of
# an object riding C1 with where the LAV put the same object's front at LAH1's height
# (both as offsets against C1's position): 37.5 mm is beyond the band (10 mm) plus the
# quantization of both (LAH pitch 5 mm, LAV one poll of travel, about 12 mm).
# The recovery is not asserted: whether the broiler comes to rest before E_D (judged
# again, the verdict clears) or beyond it (held until LAH1 reads nothing blocked)
# depends on the poll phase.
name: offset
description: In-range +1 mA offset on LAH1 leading -> implausible edge, sensor fault and safe state
seed: 24
duration_s: 6.0
plant:
  objects:
    - {shape: broiler, length_m: 0.2, height_m: 0.18, x0_m: 0.9}
    - {shape: broiler, length_m: 0.2, height_m: 0.18, gap_m: 0.6}
    - {shape: broiler, length_m: 0.2, height_m: 0.18, gap_m: 0.6}
faults:
  - {kind: offset, signal: lah1_leading, offset: 1.0, at_s: 1.0, duration_s: 2.0}
expect:
  - kind: sensor_fault
    within_s: 0.8
    why: >-
      the first broiler's edges are judged from the poll its rear has passed the LAV
      (front 0.3 m on LAH1, about 1.3 s) until it reaches E_D; three implausible polls in
      a row (sensor_checks.implausible_polls, 120 ms) after that: about 0.45 s after the
      fault's start, 0.35 s margin for the poll phase and law 14's speed
  - kind: safe_state
    within_s: 0.8
    why: the safe state follows the implausible edge in the same poll
  - kind: no_false_slip_alarm
    why: an offset is a constant displacement of one edge, not a motion against the belt
  - kind: real_time
