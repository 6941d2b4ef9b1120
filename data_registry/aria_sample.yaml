# The real Aria Gen 2 sample recording shipped beside the project (../shared/data/aria),
# ingested as one in-the-wild demo. Paths are relative to the project root.
name: aria_sample
prompts: []
recordings:
  - id: gen2-sample
    role: in_the_wild
    kind: aria_vrs
    path: ../shared/data/aria/gen2/aria_gen2_unit_test_sequence.vrs
