# Drawer Opening: slide a white storage drawer open (AINA appendix). Simulated: 1 in-scene demo + 50 in-the-wild demos (the paper's amounts).
# preset=quick: 1 + 4 demos for tests and first runs. Seeds fix each demo (placement, person, motion).
name: drawer
prompts: ["white box"]
instruction: "slide the white drawer open"   # the task in words: the LeRobot episodes' task
placement_range_m: [0.5, 0.3]
success: "drawer at >= 75% of its travel and at rest"
recordings:
  - {id: scene-000, role: in_scene, kind: sim_scene, seed: 2000}
  - {id: wild-000, role: in_the_wild, kind: sim_wild, seed: 2001}
  - {id: wild-001, role: in_the_wild, kind: sim_wild, seed: 2002}
  - {id: wild-002, role: in_the_wild, kind: sim_wild, seed: 2003}
  - {id: wild-003, role: in_the_wild, kind: sim_wild, seed: 2004}
  - {id: wild-004, role: in_the_wild, kind: sim_wild, seed: 2005}
  - {id: wild-005, role: in_the_wild, kind: sim_wild, seed: 2006}
  - {id: wild-006, role: in_the_wild, kind: sim_wild, seed: 2007}
  - {id: wild-007, role: in_the_wild, kind: sim_wild, seed: 2008}
  - {id: wild-008, role: in_the_wild, kind: sim_wild, seed: 2009}
  - {id: wild-009, role: in_the_wild, kind: sim_wild, seed: 2010}
  - {id: wild-010, role: in_the_wild, kind: sim_wild, seed: 2011}
  - {id: wild-011, role: in_the_wild, kind: sim_wild, seed: 2012}
  - {id: wild-012, role: in_the_wild, kind: sim_wild, seed: 2013}
  - {id: wild-013, role: in_the_wild, kind: sim_wild, seed: 2014}
  - {id: wild-014, role: in_the_wild, kind: sim_wild, seed: 2015}
  - {id: wild-015, role: in_the_wild, kind: sim_wild, seed: 2016}
  - {id: wild-016, role: in_the_wild, kind: sim_wild, seed: 2017}
  - {id: wild-017, role: in_the_wild, kind: sim_wild, seed: 2018}
  - {id: wild-018, role: in_the_wild, kind: sim_wild, seed: 2019}
  - {id: wild-019, role: in_the_wild, kind: sim_wild, seed: 2020}
  - {id: wild-020, role: in_the_wild, kind: sim_wild, seed: 2021}
  - {id: wild-021, role: in_the_wild, kind: sim_wild, seed: 2022}
  - {id: wild-022, role: in_the_wild, kind: sim_wild, seed: 2023}
  - {id: wild-023, role: in_the_wild, kind: sim_wild, seed: 2024}
  - {id: wild-024, role: in_the_wild, kind: sim_wild, seed: 2025}
  - {id: wild-025, role: in_the_wild, kind: sim_wild, seed: 2026}
  - {id: wild-026, role: in_the_wild, kind: sim_wild, seed: 2027}
  - {id: wild-027, role: in_the_wild, kind: sim_wild, seed: 2028}
  - {id: wild-028, role: in_the_wild, kind: sim_wild, seed: 2029}
  - {id: wild-029, role: in_the_wild, kind: sim_wild, seed: 2030}
  - {id: wild-030, role: in_the_wild, kind: sim_wild, seed: 2031}
  - {id: wild-031, role: in_the_wild, kind: sim_wild, seed: 2032}
  - {id: wild-032, role: in_the_wild, kind: sim_wild, seed: 2033}
  - {id: wild-033, role: in_the_wild, kind: sim_wild, seed: 2034}
  - {id: wild-034, role: in_the_wild, kind: sim_wild, seed: 2035}
  - {id: wild-035, role: in_the_wild, kind: sim_wild, seed: 2036}
  - {id: wild-036, role: in_the_wild, kind: sim_wild, seed: 2037}
  - {id: wild-037, role: in_the_wild, kind: sim_wild, seed: 2038}
  - {id: wild-038, role: in_the_wild, kind: sim_wild, seed: 2039}
  - {id: wild-039, role: in_the_wild, kind: sim_wild, seed: 2040}
  - {id: wild-040, role: in_the_wild, kind: sim_wild, seed: 2041}
  - {id: wild-041, role: in_the_wild, kind: sim_wild, seed: 2042}
  - {id: wild-042, role: in_the_wild, kind: sim_wild, seed: 2043}
  - {id: wild-043, role: in_the_wild, kind: sim_wild, seed: 2044}
  - {id: wild-044, role: in_the_wild, kind: sim_wild, seed: 2045}
  - {id: wild-045, role: in_the_wild, kind: sim_wild, seed: 2046}
  - {id: wild-046, role: in_the_wild, kind: sim_wild, seed: 2047}
  - {id: wild-047, role: in_the_wild, kind: sim_wild, seed: 2048}
  - {id: wild-048, role: in_the_wild, kind: sim_wild, seed: 2049}
  - {id: wild-049, role: in_the_wild, kind: sim_wild, seed: 2050}
presets:
  quick:
    recordings:
      - {id: scene-000, role: in_scene, kind: sim_scene, seed: 2000}
      - {id: wild-000, role: in_the_wild, kind: sim_wild, seed: 2001}
      - {id: wild-001, role: in_the_wild, kind: sim_wild, seed: 2002}
      - {id: wild-002, role: in_the_wild, kind: sim_wild, seed: 2003}
      - {id: wild-003, role: in_the_wild, kind: sim_wild, seed: 2004}
