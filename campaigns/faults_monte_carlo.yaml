# yaml-language-server: $schema=../docs/schemas/campaign.schema.json
# Monte Carlo over the fault suite: each sample picks one of these fault scenarios at
# random and moves its fault's onset by a random amount; every run keeps the scenario's
# own expectations (a safe state within its time of the fault, a sensor fault, the
# recovery after it). Its default size (6 samples, virtual time) fits CI; a study runs
# thousands: `hilrig campaign campaigns/faults_monte_carlo.yaml --samples 2000`.
name: faults_monte_carlo
description: random fault kinds (seven scenarios of the fault suite) at random onsets
scenarios:
  - ../scenarios/faults/modbus_delay.yaml
  - ../scenarios/faults/modbus_exception.yaml
  - ../scenarios/faults/can_silence.yaml
  - ../scenarios/faults/wire_break_lah1.yaml
  - ../scenarios/faults/short_to_supply.yaml
  - ../scenarios/faults/drive_trip.yaml
  - ../scenarios/faults/heartbeat_loss.yaml
time: virtual
random:
  samples: 6
  seed: 10  # six samples, six different fault kinds
  pick_scenario: true
  axes:
    - name: onset_shift_s
      # each scenario's faults start at 2.0 s: from 1.5 to 2.25 s here, which leaves
      # the shortest scenario (5 s) its recovery time after a 1.5 s fault
      field: faults[*].at_s
      op: add
      uniform: {low: -0.5, high: 0.25}
expect:
  - kind: pass_rate
    expectation: safe_state
    min_fraction: 1.0
    why: every fault that calls for the safe state reaches it, at any onset
  - kind: pass_rate
    expectation: sensor_fault
    min_fraction: 1.0
    why: every wiring fault is named a sensor fault
  - kind: pass_rate
    expectation: recovery
    min_fraction: 1.0
    why: the line comes back after every fault that ends
  - kind: every_run
    measurement: safe_state.latency
    max: 0.7
    why: the slowest reaction the suite allows (a drive's heartbeat lost, 0.7 s)
