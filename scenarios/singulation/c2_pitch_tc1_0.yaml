# yaml-language-server: $schema=../../docs/schemas/scenario.schema.json
# beyond_envelope_tc1_0's six broilers with C2 as the additional degree of freedom
# (singulation.c2_pitch): the cycle lost to the bird beyond the envelope still costs C1 a
# cycle, but C2 lays every bird at the pitch p = c2_speed_m_s * t_c = 0.46 m, waiting for
# the late one (docs/controller.md). Without c2_pitch the late bird lands 0.63 m behind.
name: c2_pitch_tc1_0
description: C2 holds the pitch downstream of a cycle lost beyond the envelope, t_c = 1.0 s
seed: 11
duration_s: 14.0
controller:
  singulation:
    cycle_s: 1.0
    c2_pitch: true
plant:
  surface: c1
  c1:
    tau_s: 0.25
  c2:
    tau_s: 0.25
  objects:
  - shape: broiler
    height_m: 0.2
    mass_kg: 2.0
    mu_s: 0.6
    mu_k: 0.5
    length_m: 0.25
    x0_m: 0.996
  - shape: broiler
    height_m: 0.2
    mass_kg: 2.0
    mu_s: 0.6
    mu_k: 0.5
    length_m: 0.24
    gap_m: 0.45
  - shape: broiler
    height_m: 0.2
    mass_kg: 2.0
    mu_s: 0.6
    mu_k: 0.5
    length_m: 0.27
    gap_m: 0.61
  - shape: broiler
    height_m: 0.2
    mass_kg: 2.0
    mu_s: 0.6
    mu_k: 0.5
    length_m: 0.22
    gap_m: 1.03
  - shape: broiler
    height_m: 0.2
    mass_kg: 2.0
    mu_s: 0.6
    mu_k: 0.5
    length_m: 0.28
    gap_m: 0.53
  - shape: broiler
    height_m: 0.2
    mass_kg: 2.0
    mu_s: 0.6
    mu_k: 0.5
    length_m: 0.26
    gap_m: 0.52
expect:
- kind: all_presented
  count: 6
- kind: cycle_time
  target_s: 1.0
  max_error_s: 0.1
  lost_max: 1
  why: >-
      10 % of t_c for every cycle but the one lost to the bird beyond the envelope (1.44 s in
      virtual time), which the next must regain
- kind: trigger_error
  p95_m: 0.005
- kind: c2_pitch
  pitch_m: 0.46
  max_error_m: 0.023
  why: >-
      5 % of the pitch: C2 meets each landing on law (14) within its ramp; a cycle lost
      on C1 must not reach the line downstream
- kind: no_false_slip_alarm
