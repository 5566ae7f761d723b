# yaml-language-server: $schema=../docs/schemas/campaign.schema.json
# Virtual time runs one phase of the controller's 40 ms polls against the plant, the
# same every time: a verdict can hold at that phase and not at another, and a real-time
# run, whose phase is chance, then passes or fails by it. This sweep moves plant time 0
# by 0 to 19 ticks of 2 ms (every phase of a poll period) for the scenarios below; a
# verdict that holds only at some phases is not one to trust (docs/virtual-time.md,
# "One phase per run"). `hilrig campaign campaigns/poll_phase.yaml --out out/phase
# --time virtual`: 180 runs, about 10 minutes on a 2-core machine; ci/check runs it as
# its last step. Put any scenario under `scenarios:` to sweep it; docs/virtual-time.md
# gives what the sweep of every shipped scenario found.
name: poll_phase
description: Every phase of the 40 ms polls against the plant, for scenarios whose margins are a poll or less
scenarios:
  - ../scenarios/faults/drift.yaml
  - ../scenarios/faults/freeze_inputs.yaml
  - ../scenarios/faults/offset.yaml
  - ../scenarios/singulation/mixed_tc0_8.yaml
  - ../scenarios/paper/example2_platform.yaml
  - ../scenarios/paper/example3_singulation.yaml
  - ../scenarios/paper/table4_accuracy.yaml
time: virtual
sweep:
  - name: phase_ticks
    field: virtual_time.origin_delay_ticks
    values: [0, 1, 2, 3, 4, 5, 6, 7, 8, 9, 10, 11, 12, 13, 14, 15, 16, 17, 18, 19]
expect:
  - kind: pass_rate
    expectation: run
    min_fraction: 1.0
    why: a scenario's verdict must not turn on the phase of the polls
