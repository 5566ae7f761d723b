# yaml-language-server: $schema=../../docs/schemas/scenario.schema.json
# Issue "Every fault with its safe reaction": a second master connects to a station that
# lets every connection write (factory connection mode 0), writes 0x1130 = 1 and so
# takes the write permission, and writes 0 to the output word every 100 ms for 2 s.
# The controller (configured as in the incident: no claim of the permission at connect)
# has every output write refused with exception 01: it must not run the line with
# outputs it cannot set. It keeps its connection, counts the refusal, and at the next
# poll is in the safe state (cause outputs-refused): the conveyors go to 0 on the bus.
# When the foreign master leaves, the controller's next write takes the permission, the
# safe-state lamp shows, and it recovers after its healthy polls.
name: foreign_writer
description: Another master takes the station's write permission -> safe state within two polls, recovery when it leaves
seed: 21
duration_s: 7.0
station: stations/_open_writer.yaml
controller:
  gateway:
    claim_write_permission: false
plant:
  objects:
    - {shape: broiler, length_m: 0.25, height_m: 0.2, x0_m: 0.9}
faults:
  - {kind: foreign_writer, connection_mode: 1, output_word: 0, at_s: 2.0, duration_s: 2.0}
expect:
  - kind: safe_state
    within_s: 0.2
    why: >-
      two polls (80 ms): the first write after the foreign master's claim is refused,
      the next poll commands both conveyors to 0 (gateway.refused_writes_to_safe_state 1);
      plus up to three more polls of lateness on a loaded 2-core machine
  - kind: recovery
    within_s: 2.0
    why: >-
      the first write after the foreign master closes takes the permission (one poll),
      then 25 healthy polls (1 s) before the line runs again; 0.9 s for a loaded machine
