# yaml-language-server: $schema=../../docs/schemas/scenario.schema.json
# A loose contact on LAH1's leading-edge loop: it opens for 20 ms on average (exponential),
# every 0.3 s on average, from 1.0 s for 3 s. An opening reads as a wire break (or under
# range) for at most a poll or two, rarely two polls in a row; three such episodes
# starting within sensor_checks.fault_window_s (2 s) are a sensor fault.
name: intermittent
description: Intermittent contact on LAH1 leading -> sensor fault from recurring episodes, safe state, recovery
seed: 27
duration_s: 8.0
plant:
  objects:
    - {shape: broiler, length_m: 0.2, height_m: 0.18, x0_m: 0.9}
    - {shape: broiler, length_m: 0.2, height_m: 0.18, gap_m: 0.6}
    - {shape: broiler, length_m: 0.2, height_m: 0.18, gap_m: 0.6}
faults:
  - {kind: intermittent, signal: lah1_leading, mean_open_s: 0.02, mean_closed_s: 0.3, at_s: 1.0, duration_s: 3.0}
expect:
  - kind: sensor_fault
    within_s: 2.0
    why: >-
      three episodes (sensor_checks.fault_recurrences) within 2 s: an opening reads as a
      fault once the 20 Hz filter has carried the loop under the limit (under 1 ms from
      4 mA, 11 ms from 12 mA), so a poll sees about 1.5 episodes a second here and the
      third comes 1-1.5 s after the start (the openings are seeded, the poll phase is
      not: 1.10-1.13 s over three runs); 2 s leaves half a second for an unlucky phase
  - kind: safe_state
    within_s: 2.0
    why: the safe state follows the sensor fault in the same poll
  - kind: recovery
    within_s: 4.0
    why: >-
      the last episode leaves the 2 s window (sensor_checks.fault_window_s), then 25
      healthy polls (1 s); margin for a loaded machine
  - kind: real_time
