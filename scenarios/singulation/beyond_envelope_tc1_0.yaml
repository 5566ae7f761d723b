# yaml-language-server: $schema=../../docs/schemas/scenario.schema.json
# Six broilers, t_c = 1.0 s: the third spacing (1.30 m) lies beyond the observable envelope
# (d_max 0.895 m from the controller's arrival cap; (15) alone admits up to 1.476 m). The
# controller loses that cycle (it logs cycle_lost) and must hold the next one.
name: beyond_envelope_tc1_0
description: One broiler beyond the observable envelope among five inside it, t_c = 1.0 s
seed: 11
duration_s: 14.0
controller:
  singulation:
    cycle_s: 1.0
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
- kind: no_false_slip_alarm
