# A small pipeline shaped like the real one (per-recording chain, then a fan-in),
# used by the engine tests. Its stages live in toystages/.
defaults:
  - data_registry@task: demo
  - _self_

cache:
  dir: .aina-cache
  codec: auto
  remote: null
  remote_options: {}
  remote_timeout_s: 20

executor:
  name: local
  jobs: 1

exclude: []

stages:
  ingest:
    fn: toystages.ingest:ingest
    per: recording
    source: path
    params:
      scale: 1.0
  smooth:
    fn: toystages.smooth:smooth
    inputs: [ingest]
    params:
      window: 3
      fail_items: []
      sleep_s: 0.0
  lift:
    fn: toystages.lift:lift
    inputs: [smooth]
    params:
      offset: 0.5
  pool:
    fn: toystages.pool:pool
    per: task
    inputs: [lift]
