# yaml-language-server: $schema=../docs/schemas/campaign.schema.json
# A small sweep of Example 3 (Lee & Foong, Fig. 12/13): the five broilers' spacings
# scaled, times two bird lengths; 8 runs, about a minute on a 2-core machine in virtual
# time (`hilrig campaign campaigns/example3_spacing.yaml --time virtual`), twice that
# or more in real time, one run per core (docs/campaigns.md).
name: example3_spacing
description: Example 3's spacings (x 0.8 to 1.4) and bird lengths (0.22, 0.28 m)
scenarios: [../scenarios/paper/example3_singulation.yaml]
sweep:
  - name: spacing_scale
    # every gap to the bird ahead (the first bird is placed by x0_m)
    field: plant.objects[1:].gap_m
    op: scale
    values: [0.8, 1.0, 1.2, 1.4]
  - name: length_m
    field: plant.objects[*].length_m
    values: [0.22, 0.28]
expect:
  - kind: every_run
    measurement: trigger_error.abs_error_p95
    max: 0.005
    why: the paper's accuracy goal, in every run of the sweep
  - kind: pass_rate
    expectation: no_false_slip_alarm
    min_fraction: 1.0
    why: no false alarm in any run
  - kind: pass_rate
    expectation: all_presented
    min_fraction: 1.0
    why: every bird of every run singulated
