# yaml-language-server: $schema=../../docs/schemas/scenario.schema.json
# Example 2 of Lee & Foong (Fig. 5-8, Table V): a broiler on a spring-mounted platform
# released from x0. (10a): x0 = 0.105 m gives 15.0 m/s2 (1.5 g) and the broiler held;
# x0 = 0.145 m gives 20.7 m/s2 (2.1 g) and it slipped: its friction limit lies between.
# LAH1 tracks the broiler, LAH2 (under the platform's top) the two 3 x 6 mm rods under the
# platform's ends, the LAV the broiler's profile.
name: example2
description: Broiler on the spring platform; slip or not by x0; system identification
seed: 2
duration_s: 3.0
plant:
  surface: platform
  platform: {mass_kg: 2.1945, damping_N_s_m: 2.9317, spring_N_m: 267.0, x0_m: 0.145}
  objects:
    # positions with the platform at rest; they move with its initial displacement
    - {shape: rod, length_m: 0.006, height_m: 0.003, y0_m: -0.004, mass_kg: 0.0, mu_s: 1.0, mu_k: 1.0, x0_m: 1.20}
    - {shape: rod, length_m: 0.006, height_m: 0.003, y0_m: -0.004, mass_kg: 0.0, mu_s: 1.0, mu_k: 1.0, x0_m: 1.40}
    # Table V's broiler mass; a friction limit of 1.8 g, inside Example 2's bracket. Its
    # front swings within 1.185..1.475 m, upstream of E_D (plant 1.5 m), so that the
    # controller watches it as an object on its surface, never as one being singulated
    - {shape: broiler, length_m: 0.28, height_m: 0.25, mass_kg: 1.5471, mu_s: 1.8, mu_k: 1.5, x0_m: 1.33}
  # no conveyor and no singulator here
  c1_end_m: 4.0
  c2_entry_m: 4.2
sensors:
  # LAH2 under the platform's top (plant coordinates): it sees the rods mounted under
  # it (4 to 1 mm below the top), never the broiler standing on it
  lah2: {x_m: 1.0, height_m: -0.0025}
variants:
  - name: x0_105mm
    plant: {platform: {x0_m: 0.105}}
    controller: &platform_reference
      # the broiler's surface is the platform, whose motion LAH2 measures: slip of
      # LAH1's object is judged against LAH2, not against a conveyor drive
      slip: {surface_reference: lah2}
    expect:
      - kind: no_false_slip_alarm
        why: 1.5 g stays under the broiler's 1.8 g friction limit
      - kind: real_time
  - name: x0_145mm
    controller: *platform_reference
    expect:
      - kind: slip_detected
        within_s: 0.2
        why: the slip starts at release and lasts about 0.1 s; five polls to alarm
      - kind: no_false_slip_alarm
        why: >-
          the broiler rides the platform again after its slip, displaced: the alarm must
          clear after its hold, not stay lit for as long as the broiler stays displaced
      - kind: real_time
  - name: free_response
    # Table V's identification run: the platform alone from 0.15 m
    controller: *platform_reference
    plant:
      platform: {x0_m: 0.15}
      objects:
        - {shape: rod, length_m: 0.006, height_m: 0.003, y0_m: -0.004, mass_kg: 0.0, mu_s: 1.0, mu_k: 1.0, x0_m: 1.20}
        - {shape: rod, length_m: 0.006, height_m: 0.003, y0_m: -0.004, mass_kg: 0.0, mu_s: 1.0, mu_k: 1.0, x0_m: 1.40}
    expect:
      - kind: platform_identified
        mass_kg: 2.1945
        damping_N_s_m: 2.9317
        spring_N_m: 267.0
        tolerance: 0.05
        why: Table V within 5 %, from LAH2 at the controller's 40 ms polls
      - kind: no_false_slip_alarm
        why: >-
          nothing rides the platform; the rods LAH2 sees are its markers (with the
          drive reference they were judged against C2 and alarmed at start-up)
      - kind: real_time
