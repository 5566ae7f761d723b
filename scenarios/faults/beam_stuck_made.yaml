# yaml-language-server: $schema=../../docs/schemas/scenario.schema.json
# LAH1's beam 70 always reads made (clear), inside the silhouette of every broiler that
# passes it. The array's last- and first-beam-blocked outputs skip a made beam only when
# an edge lies on it: that edge reads one pitch (5 mm) behind for the time it takes to
# cross the beam (under 17 ms at 0.3 m/s: at most one poll in a row). Nothing in the
# outputs tells the beam is faulty. What the controller owes: no false slip alarm, no
# implausible edge (5 mm lies inside the edge check's band), every object presented, and
# the trigger within its usual accuracy.
name: beam_stuck_made
description: A stuck-made LAH1 beam inside the objects -> no false alarm, singulation carries on
seed: 28
duration_s: 7.0
plant:
  objects:
    - {shape: broiler, length_m: 0.2, height_m: 0.18, x0_m: 0.9}
    - {shape: broiler, length_m: 0.2, height_m: 0.18, gap_m: 0.6}
    - {shape: broiler, length_m: 0.2, height_m: 0.18, gap_m: 0.6}
faults:
  - {kind: beam_stuck_made, array: lah1, beam: 70, at_s: 0.0}
expect:
  - kind: no_false_slip_alarm
  - kind: all_presented
    count: 3
  - kind: trigger_error
    p95_m: 0.0075
    why: >-
      example 3's 5 mm goal plus half a pitch: with three triggers the p95 is the worst
      one, and an edge on beam 70 (0.345 m, upstream of E_D) misreads by a pitch for at
      most one of the eight polls the front estimate averages (0.6 mm); measured 2.3, 4.1
      and 3.0 mm, and 5.1 mm in a run on a loaded machine whose drives' TPDOs went stale
      (a safe state and recovery mid-run)
  - kind: real_time
