# The real Aria Gen 2 sample recording shipped beside the project, ingested as one in-the-wild
# demo. ${shared:…} is a path under $AINA_SHARED_DIR (default: ../shared beside the checkout).
name: aria_sample
prompts: []
recordings:
  - id: gen2-sample
    role: in_the_wild
    kind: aria_vrs
    path: ${shared:data/aria/gen2/aria_gen2_unit_test_sequence.vrs}
