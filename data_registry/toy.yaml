# Toy Picking: pick a soft pink toy and drop it into a fixed bowl (AINA appendix). Simulated: 1 in-scene demo + 50 in-the-wild demos (the paper's amounts).
# preset=quick: 1 + 4 demos for tests and first runs. Seeds fix each demo (placement, person, motion).
name: toy
prompts: ["pink toy", "bowl"]
instruction: "pick up the pink toy and drop it into the bowl"   # the task in words: the LeRobot episodes' task
anchor_prompt: bowl   # align on the bowl: it stays put (the evaluation fixes it); the toy lies elsewhere in every demo
align_yaw: hand       # the bowl is round: its cloud says nothing about the yaw, the hand does (objects: the default)
hints: {"pink toy": {size_m: [0.05, 0.12]}}  # segment: the toy is 8 cm long; a smaller cluster it is touched through
                                            # first (wild-039: 3 cm, 7-9 cm above the table) is not the toy
placement_range_m: [0.3, 0.3]
success: "toy inside the bowl and at rest"
recordings:
  - {id: scene-000, role: in_scene, kind: sim_scene, seed: 3100}
  - {id: wild-000, role: in_the_wild, kind: sim_wild, seed: 3001}
  - {id: wild-001, role: in_the_wild, kind: sim_wild, seed: 3002}
  - {id: wild-002, role: in_the_wild, kind: sim_wild, seed: 3003}
  - {id: wild-003, role: in_the_wild, kind: sim_wild, seed: 3004}
  - {id: wild-004, role: in_the_wild, kind: sim_wild, seed: 3005}
  - {id: wild-005, role: in_the_wild, kind: sim_wild, seed: 3006}
  - {id: wild-006, role: in_the_wild, kind: sim_wild, seed: 3007}
  - {id: wild-007, role: in_the_wild, kind: sim_wild, seed: 3008}
  - {id: wild-008, role: in_the_wild, kind: sim_wild, seed: 3009}
  - {id: wild-009, role: in_the_wild, kind: sim_wild, seed: 3010}
  - {id: wild-010, role: in_the_wild, kind: sim_wild, seed: 3011}
  - {id: wild-011, role: in_the_wild, kind: sim_wild, seed: 3012}
  - {id: wild-012, role: in_the_wild, kind: sim_wild, seed: 3013}
  - {id: wild-013, role: in_the_wild, kind: sim_wild, seed: 3014}
  - {id: wild-014, role: in_the_wild, kind: sim_wild, seed: 3015}
  - {id: wild-015, role: in_the_wild, kind: sim_wild, seed: 3016}
  - {id: wild-016, role: in_the_wild, kind: sim_wild, seed: 3017}
  - {id: wild-017, role: in_the_wild, kind: sim_wild, seed: 3018}
  - {id: wild-018, role: in_the_wild, kind: sim_wild, seed: 3019}
  - {id: wild-019, role: in_the_wild, kind: sim_wild, seed: 3020}
  - {id: wild-020, role: in_the_wild, kind: sim_wild, seed: 3021}
  - {id: wild-021, role: in_the_wild, kind: sim_wild, seed: 3022}
  - {id: wild-022, role: in_the_wild, kind: sim_wild, seed: 3023}
  - {id: wild-023, role: in_the_wild, kind: sim_wild, seed: 3024}
  - {id: wild-024, role: in_the_wild, kind: sim_wild, seed: 3025}
  - {id: wild-025, role: in_the_wild, kind: sim_wild, seed: 3026}
  - {id: wild-026, role: in_the_wild, kind: sim_wild, seed: 3027}
  - {id: wild-027, role: in_the_wild, kind: sim_wild, seed: 3028}
  - {id: wild-028, role: in_the_wild, kind: sim_wild, seed: 3029}
  - {id: wild-029, role: in_the_wild, kind: sim_wild, seed: 3030}
  - {id: wild-030, role: in_the_wild, kind: sim_wild, seed: 3031}
  - {id: wild-031, role: in_the_wild, kind: sim_wild, seed: 3032}
  - {id: wild-032, role: in_the_wild, kind: sim_wild, seed: 3033}
  - {id: wild-033, role: in_the_wild, kind: sim_wild, seed: 3034}
  - {id: wild-034, role: in_the_wild, kind: sim_wild, seed: 3035}
  - {id: wild-035, role: in_the_wild, kind: sim_wild, seed: 3036}
  - {id: wild-036, role: in_the_wild, kind: sim_wild, seed: 3037}
  - {id: wild-037, role: in_the_wild, kind: sim_wild, seed: 3038}
  - {id: wild-038, role: in_the_wild, kind: sim_wild, seed: 3039}
  - {id: wild-039, role: in_the_wild, kind: sim_wild, seed: 3040}
  - {id: wild-040, role: in_the_wild, kind: sim_wild, seed: 3041}
  - {id: wild-041, role: in_the_wild, kind: sim_wild, seed: 3042}
  - {id: wild-042, role: in_the_wild, kind: sim_wild, seed: 3043}
  - {id: wild-043, role: in_the_wild, kind: sim_wild, seed: 3044}
  - {id: wild-044, role: in_the_wild, kind: sim_wild, seed: 3045}
  - {id: wild-045, role: in_the_wild, kind: sim_wild, seed: 3046}
  - {id: wild-046, role: in_the_wild, kind: sim_wild, seed: 3047}
  - {id: wild-047, role: in_the_wild, kind: sim_wild, seed: 3048}
  - {id: wild-048, role: in_the_wild, kind: sim_wild, seed: 3049}
  - {id: wild-049, role: in_the_wild, kind: sim_wild, seed: 3050}
presets:
  quick:
    recordings:
      - {id: scene-000, role: in_scene, kind: sim_scene, seed: 3100}
      - {id: wild-000, role: in_the_wild, kind: sim_wild, seed: 3001}
      - {id: wild-001, role: in_the_wild, kind: sim_wild, seed: 3002}
      - {id: wild-002, role: in_the_wild, kind: sim_wild, seed: 3003}
      - {id: wild-003, role: in_the_wild, kind: sim_wild, seed: 3004}
