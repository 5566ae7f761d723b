# yaml-language-server: $schema=../../docs/schemas/scenario.schema.json
# The gateway reboots: every connection reset, new ones refused for 2 s, outputs at 0.
# The controller must reach the safe state after its configured number of lost polls,
# and recover by itself once the gateway is back.
name: gateway_reboot
description: Gateway reboot -> safe state, then recovery after the gateway is back
seed: 14
duration_s: 8.0
plant:
  objects:
    - {shape: broiler, length_m: 0.25, height_m: 0.2, x0_m: 0.9}
faults:
  - {kind: gateway_reboot, offline_s: 2.0, at_s: 2.0}
expect:
  - kind: safe_state
    within_s: 0.3
    why: 5 lost polls (gateway.loss_polls_to_safe_state) x 40 ms = 200 ms, plus a poll of phase and the drives' reaction
  - kind: recovery
    within_s: 4.0
    why: >-
      after the 2 s offline: reconnect backoff up to 2 s (gateway.reconnect_max_s), then
      25 healthy polls (1 s)
# No real_time expectation: the controller's poll period is what this fault disturbs
# (the rig's own real-time verdict still applies).
