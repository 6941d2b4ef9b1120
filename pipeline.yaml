# The AINA pipeline as a declarative DAG (composed with Hydra).
#   stages.<name>: fn (module:function), per (recording | task), inputs, params,
#                  roles (which recordings), source (registry field of the raw input),
#                  versions (third-party packages whose version changes results),
#                  task_fields (the registry fields a stage reads: only they enter its key, so a new
#                  segment hint does not re-simulate; reading an undeclared field is an error).
#                  params_class (the typed dataclass holding the stage's parameters: their defaults, checks
#                  and help; `aina params <stage>` lists them), params (values that differ, and links).
# Override params as <stage>.<param>=value (e.g. ingest.rate_hz=5); pick the task with task=<name>
# (a file in data_registry/). Stages of later issues (rectify ... evaluate) are added here as they land.
defaults:
  - data_registry@task: toaster
  - stage_params          # every stage's parameter defaults, from its params_class (aina_pipe/params),
                          # and the layout's (layout_class)
  - _self_

cache:
  dir: .aina-cache        # local tier, relative to this file unless absolute
  codec: auto             # auto (lz4:3 with byte shuffle for every array), none, or blosc codec[:level]
  remote: null            # shared second tier, any fsspec URL, e.g. s3://lab-bucket/aina
  remote_options: {}      # fsspec options (e.g. endpoint_url); put credentials in the environment
  remote_timeout_s: 20    # deadline per remote call; past it the run goes on locally, with one warning

executor:
  name: local             # local (process pool, -j N) or dask (executor=dask)
  jobs: 1                 # -j N
  address: null           # dask: an existing scheduler (tcp://host:8786); null starts a LocalCluster of `jobs` workers
  retries: 2              # dask: attempts after a worker dies mid-task

preset: null              # a registry preset, e.g. preset=quick (1 in-scene + 4 short in-the-wild demos)
exclude: []              # recordings (ids or globs) left out of the task, e.g. exclude=[wild-017] for one that fails
variant: aina             # training-set variant (the paper's Table I): aina | in_scene_only | wild_only |
                          # scene_transform_wild | scene_train_wild — each its own cached dataset

layout_class: aina_pipe.world.layout:SceneLayout  # `layout:`, the in-scene layout simulate, replay and evaluate read
                          # (robot base frame, m, rad): its fields' defaults, composed with stage_params;
                          # override layout.<field>=…, `aina params layout` lists them

targets:                  # named groups for `aina run <target>` / make
  dataset: [augment]
  export: [lerobot_training, lerobot_robot]   # `aina export lerobot`, `make export`

stages:
  simulate:               # simulated recordings (kind sim_wild | sim_scene); real ones pass through
    fn: stages.simulate:simulate
    task_fields: [name]
    per: recording
    versions: [mujoco, opencv-contrib-python-headless, projectaria-tools, trimesh]
    params_class: aina_pipe.params.simulate:SimulateParams
    params:
      render_for_rectify:     # in the wild: render only the SLAM pixels this rectification reads
        focal_scale: ${stages.rectify.params.focal_scale}
        width: ${stages.rectify.params.width}
        height: ${stages.rectify.params.height}
        min_depth_m: ${stages.rectify.params.min_depth_m}
      layout: ${layout}       # in scene: where the robot, its table and the task stand
  ingest:
    fn: stages.ingest:ingest
    per: recording
    inputs: [simulate]
    source: path          # real recordings: the file whose content hash enters the key
    versions: [projectaria-tools, opencv-contrib-python-headless]
    params_class: aina_pipe.params.ingest:IngestParams
  rectify:                # front SLAM fisheye pair -> one rectified pinhole pair (AINA's construction)
    fn: stages.rectify:rectify
    per: recording
    roles: [in_the_wild]
    inputs: [ingest]
    source: mps_dir       # the MPS folder's content enters the key (its slam/online_calibration.jsonl)
    versions: [projectaria-tools, opencv-contrib-python-headless, scipy]
    params_class: aina_pipe.params.rectify:RectifyParams
  disparity:
    fn: stages.disparity:disparity
    per: recording
    roles: [in_the_wild]
    inputs: [rectify]
    versions: [opencv-contrib-python-headless]
    params_class: aina_pipe.params.disparity:DisparityParams
  depth:
    fn: stages.depth:depth
    per: recording
    roles: [in_the_wild]
    inputs: [rectify, disparity]
    params_class: aina_pipe.params.depth:DepthParams
  hands2d:                # in scene: 2D hand keypoints per view
    fn: stages.hands2d:hands2d
    per: recording
    roles: [in_scene]
    inputs: [ingest]
    params_class: aina_pipe.params.hands2d:Hands2dParams
  triangulate:            # in scene: DLT over the views -> hand landmarks in the robot base frame
    fn: stages.triangulate:triangulate
    per: recording
    roles: [in_scene]
    inputs: [ingest, hands2d]
    params_class: aina_pipe.params.triangulate:TriangulateParams
  segment:                # masks of the prompted objects in the first frame, every view (rect_left / RGB-D cameras)
    fn: stages.segment:segment
    task_fields: [name, prompts, hints]
    per: recording
    inputs: [ingest, {stage: rectify, optional: true}, {stage: depth, optional: true},
             {stage: triangulate, optional: true}]
    versions: [open3d-cpu, opencv-contrib-python-headless, scipy]
    params_class: aina_pipe.params.segment:SegmentParams
  track:                  # query points on the masks, tracked through the recording (rect_left)
    fn: stages.track:track
    per: recording
    inputs: [ingest, segment, {stage: rectify, optional: true}, {stage: triangulate, optional: true}]
    versions: [opencv-contrib-python-headless, scipy]
    params_class: aina_pipe.params.track:TrackParams
  unproject:              # tracked pixels + depth + poses -> object points O (T, N, 3) and fingertips F (T, 5, 3), world
    fn: stages.unproject:unproject
    per: recording
    inputs: [ingest, track, {stage: rectify, optional: true}, {stage: depth, optional: true},
             {stage: triangulate, optional: true}]
    params_class: aina_pipe.params.unproject:UnprojectParams
  align:                  # in the wild -> robot base: Kabsch yaw of the initial hand, refined with the offset on the object clouds
    fn: stages.align:align
    task_fields: [name, prompts, anchor_prompt, align_yaw]
    per: recording
    roles: [in_the_wild]
    inputs: [ingest, unproject, {stage: unproject, roles: [in_scene], as: scene}, segment,
             {stage: segment, roles: [in_scene], as: scene_segment}, {stage: ingest, roles: [in_scene], as: scene_ingest}]
    versions: [scipy, open3d-cpu, opencv-contrib-python-headless]
    params_class: aina_pipe.params.align:AlignParams
    params:
      contact_style: ${stages.retarget.params.contact_style}        # which tasks press (their press weighs in)
      contact_radius_m: ${stages.retarget.params.contact_radius_m}  # what counts as the press's contact
  retarget:               # the person's fingertips mapped onto the Ability Hand (wrist pose + per-finger joints)
    fn: stages.retarget:retarget
    task_fields: [name]
    per: recording
    inputs: [unproject]
    versions: [mujoco, scipy]
    params_class: aina_pipe.params.retarget:RetargetParams
  augment:                # the training set of one variant: episodes in the robot base frame, split by recording
    fn: stages.augment:augment
    task_fields: [name, prompts, anchor_prompt]
    per: task
    inputs: [{stage: align, roles: [in_the_wild]}, {stage: unproject, roles: [in_scene], as: scene},
             {stage: unproject, roles: [in_the_wild], as: wild}, {stage: retarget, as: robot_hand}]
    params_class: aina_pipe.params.augment:AugmentParams
    params:
      variant: ${variant}
  train:                  # the fingertip policy (vector-neuron point transformer), resumable
    fn: stages.train:train
    task_fields: [name]
    per: task
    inputs: [augment]
    versions: [torch, safetensors]
    params_class: aina_pipe.params.train:TrainParams
  replay:                 # the data's ceiling: every training episode executed as the dataset holds it, on the
                          # evaluation's first seeds, through the evaluation's rollout (its settings below)
    fn: stages.replay:replay
    task_fields: [name, success, prompts, anchor_prompt, align_yaw]
    per: task
    inputs: [augment, {stage: unproject, roles: [in_scene], as: scene},
             {stage: retarget, roles: [in_scene], as: scene_hand}]
    versions: [mujoco, mink, scipy]
    params_class: aina_pipe.params.rollout:ReplayParams
    params:
      seed0: ${stages.evaluate.params.seed0}
      obs_noise_m: ${stages.evaluate.params.obs_noise_m}
      execution: ${stages.evaluate.params.execution}
      execute_steps: ${stages.evaluate.params.execute_steps}
      horizon_s: ${stages.evaluate.params.horizon_s}
      grasp_heuristic: ${stages.evaluate.params.grasp_heuristic}
      grasp_threshold_m: ${stages.evaluate.params.grasp_threshold_m}
      grasp_on_touch: ${stages.evaluate.params.grasp_on_touch}
      push_m: ${stages.evaluate.params.push_m}
      push_radius_m: ${stages.evaluate.params.push_radius_m}
      start: ${stages.evaluate.params.start}
      hand_orientation_cost: ${stages.evaluate.params.hand_orientation_cost}
      hand_orientation_follows_object: ${stages.evaluate.params.hand_orientation_follows_object}
      start_object: ${stages.evaluate.params.start_object}
      push_m_by_task: ${stages.evaluate.params.push_m_by_task}
      grasp_threshold_m_by_task: ${stages.evaluate.params.grasp_threshold_m_by_task}
      grasp_closure: ${stages.evaluate.params.grasp_closure}
      closure_reach_m: ${stages.evaluate.params.closure_reach_m}
      closure_squeeze_m: ${stages.evaluate.params.closure_squeeze_m}
      closure_release_m: ${stages.evaluate.params.closure_release_m}
      contact_radius_m: ${stages.evaluate.params.contact_radius_m}
      grip_centring_m: ${stages.evaluate.params.grip_centring_m}
      layout: ${stages.evaluate.params.layout}
      perception: ${stages.evaluate.params.perception}
      perception_stride_px: ${stages.evaluate.params.perception_stride_px}
      jobs: ${stages.evaluate.params.jobs}
  evaluate:               # closed-loop rollouts: the robot in the task scene, policy -> grasp heuristic -> IK -> physics
    fn: stages.evaluate:evaluate
    task_fields: [name, success, prompts, anchor_prompt]
    per: task
    inputs: [train, replay, augment, {stage: retarget, roles: [in_scene], as: scene_hand},
             {stage: segment, roles: [in_scene], as: scene_segment}, {stage: unproject, roles: [in_scene], as: scene}]
    versions: [mujoco, mink, torch, open3d-cpu, opencv-contrib-python-headless]
    params_class: aina_pipe.params.rollout:EvaluateParams
    params:
      perception:           # the closed loop perceives with the dataset's segment / track / unproject params
        segment: ${stages.segment.params}
        track: ${stages.track.params}
        unproject: ${stages.unproject.params}
      contact_radius_m: ${stages.retarget.params.contact_radius_m}  # what counts as contact for the starts
      layout: ${layout}     # the in-scene layout simulate puts the task in
  lerobot_training:       # the training set as a LeRobot dataset (v3), written by LeRobot 0.4.4 in .venv-lerobot
    fn: stages.lerobot_training:lerobot_training
    task_fields: [name, instruction]
    per: task
    inputs: [augment, {stage: align, roles: [in_the_wild]}, {stage: ingest}, {stage: rectify, roles: [in_the_wild]}]
    versions: [lerobot@requirements-lerobot.txt]
    params_class: aina_pipe.params.lerobot:LerobotTrainingParams
  lerobot_robot:          # the robot replaying the training episodes (the replay stage's executions) as a LeRobot dataset
    fn: stages.lerobot_robot:lerobot_robot
    task_fields: [name, instruction]
    per: task
    inputs: [replay, augment]
    versions: [lerobot@requirements-lerobot.txt, mujoco]
    params_class: aina_pipe.params.lerobot:LerobotRobotParams
    params:
      vcodec: ${stages.lerobot_training.params.vcodec}
