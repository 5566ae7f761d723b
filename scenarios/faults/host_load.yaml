# yaml-language-server: $schema=../../docs/schemas/scenario.schema.json
# Example 3's line (scenarios/paper/example3_singulation.yaml, same plant) in real time
# with one busy process beside the controller from 1 s to 10 s: on a 2-core host the
# rig, the controller and the busy loop then share two cores, and the controller's polls,
# its CAN listener and its trigger timing jitter by milliseconds. What a controller owes
# a host that is busy now and then: no false alarm, every broiler presented, and its
# poll period kept. A busy neighbour changes nothing in virtual time, where the rig
# keeps every participant's time, so this file runs in real time.
name: host_load
description: Example 3 in real time beside a busy process -> no false slip alarm, every broiler presented
seed: 3
time: real
duration_s: 11.0
plant:
  surface: c1
  c1: {tau_s: 0.25}
  c2: {tau_s: 0.25}
  objects:
    - {shape: broiler, length_m: 0.25, height_m: 0.20, mass_kg: 2.0, mu_s: 0.6, mu_k: 0.5, x0_m: 0.996}
    - {shape: broiler, length_m: 0.25, height_m: 0.20, mass_kg: 2.0, mu_s: 0.6, mu_k: 0.5, gap_m: 0.152}
    - {shape: broiler, length_m: 0.25, height_m: 0.20, mass_kg: 2.0, mu_s: 0.6, mu_k: 0.5, gap_m: 0.305}
    - {shape: broiler, length_m: 0.25, height_m: 0.20, mass_kg: 2.0, mu_s: 0.6, mu_k: 0.5, gap_m: 0.457}
    - {shape: broiler, length_m: 0.25, height_m: 0.20, mass_kg: 2.0, mu_s: 0.6, mu_k: 0.5, gap_m: 0.203}
faults:
  - {kind: host_load, processes: 1, duty: 1.0, at_s: 1.0, duration_s: 9.0}
expect:
  - kind: no_false_slip_alarm
    why: a late poll or a late CAN frame is not a motion of a broiler against its belt
  - kind: all_presented
    count: 5
  - kind: trigger_error
    p95_m: 0.020
    why: >-
      as example3_real_time's: the host's scheduling moves a trigger by a few ms at up
      to 1 m/s (p95 2.5 to 14.7 mm over ten unloaded real-time runs)
