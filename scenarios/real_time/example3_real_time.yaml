# yaml-language-server: $schema=../../docs/schemas/scenario.schema.json
# Example 3 (scenarios/paper/example3_singulation.yaml, same plant) in real time: the
# guard of the real-time path in CI. Its verdicts are about the path (every broiler
# presented, no false alarm, the controller keeping its poll period, the rig keeping real
# time), with the trigger margin this host's timing gives; the paper's 5 mm and the
# cycle times are asserted in virtual time, where the host's scheduling changes nothing.
name: example3_real_time
description: Example 3 in real time, guarding the real-time path (the paper's accuracy is asserted in virtual time)
seed: 3
# the wall clock keeps time here (pytest scenarios/ runs this file in real time only)
time: real
duration_s: 11.0
plant:
  surface: c1
  c1: {tau_s: 0.25}
  c2: {tau_s: 0.25}
  objects:
    # The paper lists five spacings for five objects: we read each as the gap to the
    # object ahead, the first one's to the object presented just before the run, whose
    # front was at E_D (plant x 1.5 m): so B1's front starts 0.254 m + 0.25 m upstream.
    - {shape: broiler, length_m: 0.25, height_m: 0.20, mass_kg: 2.0, mu_s: 0.6, mu_k: 0.5, x0_m: 0.996}
    - {shape: broiler, length_m: 0.25, height_m: 0.20, mass_kg: 2.0, mu_s: 0.6, mu_k: 0.5, gap_m: 0.152}
    - {shape: broiler, length_m: 0.25, height_m: 0.20, mass_kg: 2.0, mu_s: 0.6, mu_k: 0.5, gap_m: 0.305}
    - {shape: broiler, length_m: 0.25, height_m: 0.20, mass_kg: 2.0, mu_s: 0.6, mu_k: 0.5, gap_m: 0.457}
    - {shape: broiler, length_m: 0.25, height_m: 0.20, mass_kg: 2.0, mu_s: 0.6, mu_k: 0.5, gap_m: 0.203}
expect:
  - kind: all_presented
    count: 5
  - kind: trigger_error
    p95_m: 0.020
    why: >-
      measured in real time on a 2-core host beside the rig: p95 2.5 to 14.7 mm over ten
      runs (median 5.7 mm; bench/agreement.py), the host's scheduling (a poll answered or
      a trigger sent late by a few ms at up to 1 m/s); in virtual time 1.8 mm
  - kind: no_false_slip_alarm
  - kind: real_time
    max_plant_lag_s: 0.005
    max_poll_period_error_s: 0.020
    why: 20 ms is half a poll; beyond that the controller's velocity estimates degrade
