# The AINA pipeline as a declarative DAG (composed with Hydra).
#   stages.<name>: fn (module:function), per (recording | task), inputs, params,
#                  roles (which recordings), source (registry field of the raw input),
#                  versions (third-party packages whose version changes results).
# Override params as <stage>.<param>=value (e.g. ingest.rate_hz=5); pick the task with task=<name>
# (a file in data_registry/). Stages of later issues (rectify ... evaluate) are added here as they land.
defaults:
  - data_registry@task: toaster
  - _self_

cache:
  dir: .aina-cache        # local tier, relative to this file unless absolute
  codec: auto             # auto (lz4 for integer/bool arrays, none for float), none, or blosc codec[:level]
  remote: null            # shared second tier, any fsspec URL, e.g. s3://lab-bucket/aina
  remote_options: {}      # fsspec options (e.g. endpoint_url); put credentials in the environment
  remote_timeout_s: 20    # deadline per remote call; past it the run goes on locally, with one warning

executor:
  name: local             # local (process pool, -j N) or dask (executor=dask)
  jobs: 1                 # -j N
  address: null           # dask: an existing scheduler (tcp://host:8786); null starts a LocalCluster of `jobs` workers
  retries: 2              # dask: attempts after a worker dies mid-task

preset: null              # a registry preset, e.g. preset=quick (1 in-scene + 4 short in-the-wild demos)

targets:                  # named groups for `aina run <target>` / make
  dataset: [ingest]

stages:
  simulate:               # simulated recordings (kind sim_wild | sim_scene); real ones pass through
    fn: stages.simulate:simulate
    per: recording
    versions: [mujoco, opencv-python-headless, projectaria-tools, trimesh]
    params:
      rate_hz: 10.0
      render_rgb: true
      table_height_scene: 0.75
  ingest:
    fn: stages.ingest:ingest
    per: recording
    inputs: [simulate]
    source: path          # real recordings: the file whose content hash enters the key
    versions: [projectaria-tools, opencv-python-headless]
    params:
      rate_hz: 10.0
      max_frames: null
