# Toaster Press: push the toaster's lever down (AINA appendix). Simulated: 1 in-scene demo + 50 in-the-wild demos (the paper's amounts).
# preset=quick: 1 + 4 demos for tests and first runs. Seeds fix each demo (placement, person, motion).
name: toaster
prompts: ["toaster"]
instruction: "push the toaster's lever down"   # the task in words: the LeRobot episodes' task
placement_range_m: [0.3, 0.5]
success: "lever at >= 80% of its travel"
hints: {toaster: {size_m: [0.2, 0.45]}}  # segment: clusters of another extent (m) are not the toaster (pieces split off by stereo holes)
recordings:
  - {id: scene-000, role: in_scene, kind: sim_scene, seed: 1000}
  - {id: wild-000, role: in_the_wild, kind: sim_wild, seed: 1001}
  - {id: wild-001, role: in_the_wild, kind: sim_wild, seed: 1002}
  - {id: wild-002, role: in_the_wild, kind: sim_wild, seed: 1003}
  - {id: wild-003, role: in_the_wild, kind: sim_wild, seed: 1004}
  - {id: wild-004, role: in_the_wild, kind: sim_wild, seed: 1005}
  - {id: wild-005, role: in_the_wild, kind: sim_wild, seed: 1006}
  - {id: wild-006, role: in_the_wild, kind: sim_wild, seed: 1007}
  - {id: wild-007, role: in_the_wild, kind: sim_wild, seed: 1008}
  - {id: wild-008, role: in_the_wild, kind: sim_wild, seed: 1009}
  - {id: wild-009, role: in_the_wild, kind: sim_wild, seed: 1010}
  - {id: wild-010, role: in_the_wild, kind: sim_wild, seed: 1011}
  - {id: wild-011, role: in_the_wild, kind: sim_wild, seed: 1012}
  - {id: wild-012, role: in_the_wild, kind: sim_wild, seed: 1013}
  - {id: wild-013, role: in_the_wild, kind: sim_wild, seed: 1014}
  - {id: wild-014, role: in_the_wild, kind: sim_wild, seed: 1015}
  - {id: wild-015, role: in_the_wild, kind: sim_wild, seed: 1016}
  - {id: wild-016, role: in_the_wild, kind: sim_wild, seed: 1017}
  - {id: wild-017, role: in_the_wild, kind: sim_wild, seed: 1018}
  - {id: wild-018, role: in_the_wild, kind: sim_wild, seed: 1019}
  - {id: wild-019, role: in_the_wild, kind: sim_wild, seed: 1020}
  - {id: wild-020, role: in_the_wild, kind: sim_wild, seed: 1021}
  - {id: wild-021, role: in_the_wild, kind: sim_wild, seed: 1022}
  - {id: wild-022, role: in_the_wild, kind: sim_wild, seed: 1023}
  - {id: wild-023, role: in_the_wild, kind: sim_wild, seed: 1024}
  - {id: wild-024, role: in_the_wild, kind: sim_wild, seed: 1025}
  - {id: wild-025, role: in_the_wild, kind: sim_wild, seed: 1026}
  - {id: wild-026, role: in_the_wild, kind: sim_wild, seed: 1027}
  - {id: wild-027, role: in_the_wild, kind: sim_wild, seed: 1028}
  - {id: wild-028, role: in_the_wild, kind: sim_wild, seed: 1029}
  - {id: wild-029, role: in_the_wild, kind: sim_wild, seed: 1030}
  - {id: wild-030, role: in_the_wild, kind: sim_wild, seed: 1031}
  - {id: wild-031, role: in_the_wild, kind: sim_wild, seed: 1032}
  - {id: wild-032, role: in_the_wild, kind: sim_wild, seed: 1033}
  - {id: wild-033, role: in_the_wild, kind: sim_wild, seed: 1034}
  - {id: wild-034, role: in_the_wild, kind: sim_wild, seed: 1035}
  - {id: wild-035, role: in_the_wild, kind: sim_wild, seed: 1036}
  - {id: wild-036, role: in_the_wild, kind: sim_wild, seed: 1037}
  - {id: wild-037, role: in_the_wild, kind: sim_wild, seed: 1038}
  - {id: wild-038, role: in_the_wild, kind: sim_wild, seed: 1039}
  - {id: wild-039, role: in_the_wild, kind: sim_wild, seed: 1040}
  - {id: wild-040, role: in_the_wild, kind: sim_wild, seed: 1041}
  - {id: wild-041, role: in_the_wild, kind: sim_wild, seed: 1042}
  - {id: wild-042, role: in_the_wild, kind: sim_wild, seed: 1043}
  - {id: wild-043, role: in_the_wild, kind: sim_wild, seed: 1044}
  - {id: wild-044, role: in_the_wild, kind: sim_wild, seed: 1045}
  - {id: wild-045, role: in_the_wild, kind: sim_wild, seed: 1046}
  - {id: wild-046, role: in_the_wild, kind: sim_wild, seed: 1047}
  - {id: wild-047, role: in_the_wild, kind: sim_wild, seed: 1048}
  - {id: wild-048, role: in_the_wild, kind: sim_wild, seed: 1049}
  - {id: wild-049, role: in_the_wild, kind: sim_wild, seed: 1050}
presets:
  quick:
    recordings:
      - {id: scene-000, role: in_scene, kind: sim_scene, seed: 1000}
      - {id: wild-000, role: in_the_wild, kind: sim_wild, seed: 1001}
      - {id: wild-001, role: in_the_wild, kind: sim_wild, seed: 1002}
      - {id: wild-002, role: in_the_wild, kind: sim_wild, seed: 1003}
      - {id: wild-003, role: in_the_wild, kind: sim_wild, seed: 1004}
