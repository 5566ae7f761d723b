# yaml-language-server: $schema=../../docs/schemas/scenario.schema.json
# Every Modbus reply 50 ms late for 1.5 s, past the controller's 30 ms request timeout:
# each poll times out, the controller counts them as lost and reaches the safe state;
# it recovers once the replies are on time again.
name: modbus_delay
description: Modbus replies delayed past the controller's timeout -> safe state, recovery
seed: 15
duration_s: 7.0
plant:
  objects:
    - {shape: broiler, length_m: 0.25, height_m: 0.2, x0_m: 0.9}
faults:
  - {kind: modbus_delay, delay_s: 0.05, at_s: 2.0, duration_s: 1.5}
expect:
  - kind: safe_state
    within_s: 0.35
    why: 5 timed-out polls, each up to 30 ms + 40 ms apart, plus a poll of phase
  - kind: recovery
    within_s: 3.0
    why: a reconnect (the client drops a timed-out connection) and 25 healthy polls
# No real_time expectation: the controller's poll period is what this fault disturbs
# (the rig's own real-time verdict still applies).
