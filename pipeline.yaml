# The AINA pipeline as a declarative DAG (composed with Hydra).
#   stages.<name>: fn (module:function), per (recording | task), inputs, params,
#                  roles (which recordings), source (registry field of the raw input),
#                  versions (third-party packages whose version changes results),
#                  task_fields (the registry fields a stage reads: only they enter its key, so a new
#                  segment hint does not re-simulate; reading an undeclared field is an error).
# Override params as <stage>.<param>=value (e.g. ingest.rate_hz=5); pick the task with task=<name>
# (a file in data_registry/). Stages of later issues (rectify ... evaluate) are added here as they land.
defaults:
  - data_registry@task: toaster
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

layout:                   # the in-scene layout (aina_pipe.world.layout), read by simulate, replay and evaluate;
                          # robot base frame (z up, x forward), m, rad
  base_height: 0.75       # the robot base above the simulated floor
  table_height: 0.0       # the table top in the base frame (0: the arm mounted level with it)
  table_center_xy: [0.55, 0.0]  # the table's centre in the base frame
  scene_yaw: -1.5707963267948966  # the task frame's yaw in the base frame (-pi/2: the person's side towards the robot)

targets:                  # named groups for `aina run <target>` / make
  dataset: [augment]
  export: [lerobot_training, lerobot_robot]   # `aina export lerobot`, `make export`

stages:
  simulate:               # simulated recordings (kind sim_wild | sim_scene); real ones pass through
    fn: stages.simulate:simulate
    task_fields: [name]
    per: recording
    versions: [mujoco, opencv-contrib-python-headless, projectaria-tools, trimesh]
    params:
      rate_hz: 10.0
      render_rgb: false       # the Aria RGB camera: no stage reads it, and it is a third of a wild simulation's
                              # time under -j 2 (docs/perception.md); true records it (for viewing, or your own stages)
      render_for_rectify:     # in the wild: render only the SLAM pixels this rectification reads (1.4x faster); null = all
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
    params:
      rate_hz: 10.0
      max_frames: null
      rgb_scale: 0.25       # Aria RGB (2016x1512) -> 504x378, calibration rescaled; 0 = no RGB
      hands: auto           # Aria right hand: mps (MPS hand tracking, else the on-device one) | stereo_mediapipe
                            # (MediaPipe on both front SLAM images, triangulated: no MPS) | auto (mps when the
                            # recording has hand tracking, else stereo_mediapipe). MediaPipe's version is in the
                            # entry's attrs, not its key (a machine without it keys the simulated demos alike)
  rectify:                # front SLAM fisheye pair -> one rectified pinhole pair (AINA's construction)
    fn: stages.rectify:rectify
    per: recording
    roles: [in_the_wild]
    inputs: [ingest]
    source: mps_dir       # the MPS folder's content enters the key (its slam/online_calibration.jsonl)
    versions: [projectaria-tools, opencv-contrib-python-headless, scipy]
    params:
      focal_scale: 1.25     # rectified focal = scale x SLAM focal
      width: 512
      height: 512
      min_depth_m: 0.25     # the right image extends f*B/min_depth columns to the left (near points stay matchable)
      min_overlap: 0.2      # fraction of the rectified image both cameras must see
      dark_level: 8.0       # frames darker / brighter (mean) or flatter (std) than this are flagged
      saturated_level: 247.0
      min_contrast: 2.0
      online_calibration: true  # rectify with the MPS folder's slam/online_calibration.jsonl when there is one
      online_max_spread_deg: 0.1  # ... one robust estimate for the recording when its right->left rotation varies
                                  # by at most this (p90; ~0.5 px of row at Gen 1's focal), else per frame
      refine_extrinsics: auto   # the right camera's rotation refined from matched features: auto = real
                                # recordings without online calibration; true / false (the simulator is exact)
      refine_frames: 8          # frames sampled across the recording for the refinement
      refine_detector: sift     # sift | akaze | orb (on the plane test: 0.012 / 0.02 / 0.15 deg error)
      refine_ratio: 0.8         # Lowe's ratio test, among the candidates the factory rows allow (+-30 px)
      refine_inlier_px: 2.0     # RANSAC / final inlier threshold on the rectified vertical residual
      refine_min_matches: 100   # fewer inliers: refused (warning), the calibration as given is used
      refine_max_deg: 2.0       # a larger correction is implausible: refused likewise
      refine_focal: false       # also fit the right camera's focal scale
  disparity:
    fn: stages.disparity:disparity
    per: recording
    roles: [in_the_wild]
    inputs: [rectify]
    versions: [opencv-contrib-python-headless]
    params:
      backend: sgbm         # sgbm | foundation_stereo (needs weights_path + code_path)
      min_depth_m: 0.25     # the SGBM search range is sized from this depth range
      max_depth_m: 2.5
      block_size: 7         # defaults chosen on simulated toaster/drawer/toy recordings (docs/benchmarks.md, make bench)
      p1_factor: 8          # SGBM smoothness P1 = p1_factor * block_size^2, P2 likewise
      p2_factor: 64
      uniqueness_ratio: 5
      speckle_window_size: 100
      speckle_range: 2
      lr_check: true        # left-right consistency (the right view matched on the mirrored pair)
      lr_max_diff_px: 2.0   # full-resolution px
      lr_check_scale: 0.5   # the right view matched at half resolution: 0.6x the time of a full check, same accuracy (docs/perception.md)
      normalize: clahe      # per-image photometric normalisation: the cameras expose independently
      clahe_clip: 4.0
      denoise_sigma_px: 0.0 # Gaussian pre-smoothing (px); 1.5 was the default until 2026-12-20: it widens small
                            # objects' depth edges (toy 3D error 1.56 -> 1.14 cm without it, docs/perception.md)
      fill_holes: false     # SGM's scanline hole filling (occlusions take the background): dense, but it glues objects to the table (docs/perception.md)
      fill_same_surface_px: 1.0  # a gap whose two sides differ by at most this is interpolated as one surface
      wls: false            # edge-aware WLS hole filling (dense output; see docs/perception.md for its accuracy)
      wls_lambda: 2000.0
      wls_sigma: 0.8
      wls_min_confidence: 0.0  # 0..255: WLS pixels below this confidence stay invalid (0 = dense)
      weights_path: null
      code_path: null
  depth:
    fn: stages.depth:depth
    per: recording
    roles: [in_the_wild]
    inputs: [rectify, disparity]
    params:
      min_depth_m: 0.2
      max_depth_m: 2.5
  hands2d:                # in scene: 2D hand keypoints per view
    fn: stages.hands2d:hands2d
    per: recording
    roles: [in_scene]
    inputs: [ingest]
    params:
      backend: auto         # recording (the detector output stored with it) | mediapipe (MediaPipe's hand landmarker,
                            # models from its wheel) | auto (recording when it has detections, else mediapipe)
                            # | hamer (needs the three paths below)
      min_score: 0.3        # detections below this confidence are dropped
      weights_path: null    # hamer: the checkpoint's state dict (see aina_pipe/perception/neural.py)
      code_path: null       # hamer: a checkout of geopavlakos/hamer
      data_path: null       # hamer: its _DATA folder (model_config.yaml, MANO_RIGHT.pkl)
      box_margin: 0.0       # hamer: hand boxes = the detections' bounding box grown by this (HaMeR scales it x2)
  triangulate:            # in scene: DLT over the views -> hand landmarks in the robot base frame
    fn: stages.triangulate:triangulate
    per: recording
    roles: [in_scene]
    inputs: [ingest, hands2d]
    params:
      max_gap_frames: 3     # frames seen by < 2 views are interpolated across gaps up to this, else dropped
      max_reprojection_px: 15.0
  segment:                # masks of the prompted objects in the first frame, every view (rect_left / RGB-D cameras)
    fn: stages.segment:segment
    task_fields: [name, prompts, hints]
    per: recording
    inputs: [ingest, {stage: rectify, optional: true}, {stage: depth, optional: true},
             {stage: triangulate, optional: true}]
    versions: [open3d-cpu, opencv-contrib-python-headless, scipy]
    params:
      backend: classical    # support plane (RANSAC) + clusters on it + which one the fingertips touch first
                            # | grounded_sam2 (the prompts as text; needs code_path and the two weights)
      plane_distance_m: 0.008
      min_height_m: 0.012   # above the plane
      max_height_m: 0.5
      cluster_eps_m: 0.02   # DBSCAN neighbourhood
      min_cluster_points: 40
      min_object_points: 120  # a cluster the prompts may name has at least this many depth pixels (the toy,
                              # 8 cm at ~0.5 m from the glasses, has 160-250 above the table)
      min_object_extent_m: 0.025  # ... and is at least this large
      contact_radius_m: 0.04  # fingertip-to-object distance that counts as touching (prompt 1)
      dwell_frames: 5         # touching / lingering must last this long (a hand passing a distractor does not)
      place_radius_m: 0.12    # hand-to-place horizontal distance for later prompts (e.g. the bowl)
      hand_exclusion_m: 0.04  # first-frame points this close to the hand's bones are the hand, not an object
      merge_gap_m: 0.04     # pieces of the chosen object closer than this are one object (stereo holes split them)
      inner_floor_margin_m: 0.025  # table-height points this far inside an object's footprint are its floor (a bowl's)
      extent_margin_m: 0.02  # a mask pixel's ray must meet the prism over the object's footprint, grown by this
      close_px: 5
      grow_px: 50           # GrabCut may grow a mask this far beyond its stereo points
      grabcut_iters: 4      # 0 = masks from the stereo points only
      code_path: null       # grounded_sam2: a checkout of IDEA-Research/Grounded-SAM-2
      gdino_weights_path: null  # grounded_sam2: e.g. groundingdino_swint_ogc.pth
      sam2_weights_path: null   # grounded_sam2: e.g. sam2.1_hiera_large.pt
      gdino_config: grounding_dino/groundingdino/config/GroundingDINO_SwinT_OGC.py
      sam2_config: configs/sam2.1/sam2.1_hiera_l.yaml
      box_threshold: 0.35
      text_threshold: 0.25
  track:                  # query points on the masks, tracked through the recording (rect_left)
    fn: stages.track:track
    per: recording
    inputs: [ingest, segment, {stage: rectify, optional: true}, {stage: triangulate, optional: true}]
    versions: [opencv-contrib-python-headless, scipy]
    params:
      backend: lk           # pyramidal Lucas-Kanade + forward-backward check + template check + re-detection
                            # | cotracker (CoTracker 3 offline; needs weights_path + code_path)
      num_points: 500       # N, spread evenly over the prompts
      grid_px: 4            # query points on this grid inside each mask (AINA)
      seed: 0
      window_px: 51         # LK window; large windows resist the aperture problem on weak texture
      levels: 3
      fb_max_px: 1.0
      patch_px: 15          # appearance template (normalised cross-correlation check)
      ncc_min: 0.6
      redetect_radius_px: 24
      motion_model: true    # each object's points follow one motion from the query frame (RANSAC homography /
                            # affine): drifted points dropped, lost ones predicted through it
      motion_ransac_px: 3.0
      hand_occlusion: true  # the tracked hand's silhouette occludes points; a held object follows the hand
      min_visible_fraction: 0.05  # below this after the query frame: "all tracks lost", an error
      weights_path: null    # cotracker: scaled_offline.pth
      code_path: null       # cotracker: a checkout of facebookresearch/co-tracker
  unproject:              # tracked pixels + depth + poses -> object points O (T, N, 3) and fingertips F (T, 5, 3), world
    fn: stages.unproject:unproject
    per: recording
    inputs: [ingest, track, {stage: rectify, optional: true}, {stage: depth, optional: true},
             {stage: triangulate, optional: true}]
    params:
      fill_radius_px: 3     # invalid depth at a point: median of valid depths this close
      max_gap_frames: 3     # or its previous position, for up to this many frames
      occlusion_margin_m: 0.03  # depth this much in front of the point = occluded (the hand)
      min_visible_fraction: 0.05
  align:                  # in the wild -> robot base: Kabsch yaw of the initial hand, refined with the offset on the object clouds
    fn: stages.align:align
    task_fields: [name, prompts, anchor_prompt, align_yaw]
    per: recording
    roles: [in_the_wild]
    inputs: [ingest, unproject, {stage: unproject, roles: [in_scene], as: scene}, segment,
             {stage: segment, roles: [in_scene], as: scene_segment}, {stage: ingest, roles: [in_scene], as: scene_ingest}]
    versions: [scipy, open3d-cpu, opencv-contrib-python-headless]
    params:
      keypoints: landmarks  # landmarks (all 21 both demos know at their first hand frame) | fingertips
      centroid_frames: 3    # object centroid = mean over the first frames that see the object
      refine_search_deg: 90.0  # refine the hand's yaw within +-this on the object clouds (0 = AINA exactly); the hand alone
                               # is up to 78° off with true inputs (drawer; toaster 65°): ±60 left drawer wild-040 at 90°
      object_fit: hull      # the wild cloud registered onto the faces of the in-scene object's visual hull (its measured pixels'
                            # footprint extruded from its table: a partial view is not pulled to the middle; full registries: toaster
                            # 0.20° / 1.0 cm, drawer 0.44° / 0.83 cm median) | yaw_xy (yaw + offset on the upward faces: 3.9° / 1.5 cm, 10.9° / 5.3 cm)
                            # | yaw (clouds centred on their centroids) | yaw_then_xy (the yaw of `yaw`, then yaw_xy's offset at it)
      height_from: support_plane  # z offset: the two demos' table planes (segment), each read under its object | centroid (AINA)
      fit_prompts: anchor   # centroids and object fit from the registry's anchor_prompt (default: the first prompt),
                            # e.g. the toy task's fixed bowl: toy and bowl stand differently in every demo | all
      head_in_base_m: [0.15, 0.0, 0.48]  # the fixed head-to-workspace offset of the non-aligned variants (table top at z = 0)
      doubt_min_yaw_contrast: 0.1    # attrs.doubts when the shape barely picks the yaw ((median - min) / min cost over yaw)
      doubt_max_object_fit_m: 0.015  # ... or the fitted cloud stays this far from the in-scene object (mean capped distance)
      doubt_max_plane_tilt_deg: 2.0  # ... or a demo's support plane is this far off level (not the table; the right ones: < 0.7°)
  retarget:               # the person's fingertips mapped onto the Ability Hand (wrist pose + per-finger joints)
    fn: stages.retarget:retarget
    task_fields: [name]
    per: recording
    inputs: [unproject]
    versions: [mujoco, scipy]
    params:
      contact_style: {}     # {task: fingers | press} over the measured defaults (aina_pipe/robot/retarget.py TASK_HAND)
      pitch_offset_deg: {}  # {task: deg} robot hand pitched down vs the wrist, e.g. +retarget.pitch_offset_deg.toaster=45
      contact_radius_m: 0.03  # fingertip-to-object distance that counts as contact
      min_contact_frames: 3
      fill_palm: [toy]      # tasks whose frames missing one palm landmark take it from the rigid palm of the nearest
                            # complete frame (the toy's in-scene index MCP is lost over the bowl: no release) | []
  augment:                # the training set of one variant: episodes in the robot base frame, split by recording
    fn: stages.augment:augment
    task_fields: [name, prompts, anchor_prompt]
    per: task
    inputs: [{stage: align, roles: [in_the_wild]}, {stage: unproject, roles: [in_scene], as: scene},
             {stage: unproject, roles: [in_the_wild], as: wild}, {stage: retarget, as: robot_hand}]
    params:
      variant: ${variant}
      fingertips: robot     # robot (retarget: what the Ability Hand can reach) | human (AINA: the person's as they are)
      num_points: 500       # N object points per frame (fewer: padded with a mask)
      obs_frames: 10        # To
      pred_frames: 30       # Tp
      val_fraction: 0.1     # of the in-the-wild recordings, held out whole (at least one)
      seed: 0
      translate_m: [0.3, 0.3, 0.3]   # augmentation (train split, at load time): U(-a, a) per axis
      scale: [0.8, 1.2]
      yaw_deg: 60.0
      fingertip_noise_m: 0.02        # U(-a, a) on the observed fingertips only
      drop_doubtful: true   # leave out the demos whose alignment the align stage doubts (attrs.dropped_doubtful)
      wild_view: scene      # aligned wild demos' objects as the in-scene cameras see them (the robot's view) | glasses
  train:                  # the fingertip policy (vector-neuron point transformer), resumable
    fn: stages.train:train
    task_fields: [name]
    per: task
    inputs: [augment]
    versions: [torch, safetensors]
    params:
      preset: cpu           # cpu (2 CPU cores, minutes) | paper (N = 500, 4 layers, width 512, 2000 epochs: a GPU)
      seed: 0
      max_epochs: null      # null = the preset's
      device: auto          # CUDA when present
      preset_overrides: {}  # any PolicyPreset field, e.g. +train.preset_overrides.lr=3e-4
      checkpoint_every_s: 30.0
      threads: 1            # torch CPU threads (1 beat 2 by 10x on a loaded 2-core machine; -j runs jobs side by side)
  replay:                 # the data's ceiling: every training episode executed as the dataset holds it, on the
                          # evaluation's first seeds, through the evaluation's rollout (its settings below)
    fn: stages.replay:replay
    task_fields: [name, success, prompts, anchor_prompt, align_yaw]
    per: task
    inputs: [augment, {stage: unproject, roles: [in_scene], as: scene},
             {stage: retarget, roles: [in_scene], as: scene_hand}]
    versions: [mujoco, mink, scipy]
    params:
      seeds: 10             # placements per training episode: evaluate.seed0 .. + seeds - 1
      seed0: ${stages.evaluate.params.seed0}
      episodes: all         # all | in_scene | aligned | fixed_offset | train | val
      obs: oracle           # the data's ceiling, not perception's (obs=perception costs ~30 s an episode)
      obs_noise_m: ${stages.evaluate.params.obs_noise_m}
      execution: ${stages.evaluate.params.execution}
      execute_steps: ${stages.evaluate.params.execute_steps}
      horizon_s: ${stages.evaluate.params.horizon_s}
      grasp_heuristic: ${stages.evaluate.params.grasp_heuristic}
      grasp_threshold_m: ${stages.evaluate.params.grasp_threshold_m}
      push_m: ${stages.evaluate.params.push_m}
      push_radius_m: ${stages.evaluate.params.push_radius_m}
      start: ${stages.evaluate.params.start}
      hand_orientation_cost: ${stages.evaluate.params.hand_orientation_cost}
      hand_orientation_follows_object: ${stages.evaluate.params.hand_orientation_follows_object}
      start_object: ${stages.evaluate.params.start_object}
      push_m_by_task: ${stages.evaluate.params.push_m_by_task}
      grasp_closure: ${stages.evaluate.params.grasp_closure}
      closure_reach_m: ${stages.evaluate.params.closure_reach_m}
      closure_squeeze_m: ${stages.evaluate.params.closure_squeeze_m}
      closure_release_m: ${stages.evaluate.params.closure_release_m}
      layout: ${stages.evaluate.params.layout}
      register: phases      # phases: a pick and place (the toy) follows the picked object until it grasps it, the anchor
                            # (its bowl) while it carries and drops it | anchor: every frame by the anchor object
      grasp_reference: cloud # phases: an aligned pick's object where its own points are | hand: under its grip as the
                            # in-scene demo's is under its own (the glasses' view puts the toy ~3 cm off; no gain measured)
      jobs: ${stages.evaluate.params.jobs}
  evaluate:               # closed-loop rollouts: the robot in the task scene, policy -> grasp heuristic -> IK -> physics
    fn: stages.evaluate:evaluate
    task_fields: [name, success, prompts, anchor_prompt]
    per: task
    inputs: [train, replay, augment, {stage: retarget, roles: [in_scene], as: scene_hand},
             {stage: segment, roles: [in_scene], as: scene_segment}, {stage: unproject, roles: [in_scene], as: scene}]
    versions: [mujoco, mink, torch, open3d-cpu, opencv-contrib-python-headless]
    params:
      episodes: 50
      seed0: 100000         # episode seeds seed0 .. seed0 + episodes - 1 (the same for every policy compared)
      start: demo           # demo: the hand where a training demo's was 1 s before contact, relative to the object
                            # (seeded per episode) | above_table: pre-grasp hand 30 cm above the table centre
      obs: perception       # perception: the in-scene RGB-D pair rendered every step -> segment / track / lift
                            # (the dataset's code; ~5x slower) | oracle: the surface points those cameras see,
                            # true positions + noise (fast runs) | oracle_surface: points over the whole surface
      obs_noise_m: 0.003
      execution: receding   # receding (execute the first execute_steps, re-plan) | ensemble (temporal ensembling)
      execute_steps: 10     # 1 s of each 3 s plan (measured: re-planning every step drifts; docs/closed-loop.md)
      horizon_s: 15.0
      grasp_heuristic: true # thumb within grasp_threshold_m of a finger: pull those fingertips together
      grasp_threshold_m: 0.05
      push_m: 0.02          # fingertips within push_radius_m of the object pushed this far along their motion
      push_radius_m: 0.03   # (aina_pipe.robot.contact; 0 = off; measured with the prior below: docs/closed-loop.md)
      push_m_by_task: {toy: 0.0}  # {task: m} over push_m: pushed along the carry, the toy's fingers run ahead of it and
                            # drop it (docs/closed-loop.md); {} pushes the toy too
      grasp_closure: threshold  # object: a pick and place's hand closes on the picked object's points (the toy) when the
                            # predicted thumb and a finger straddle it (aina_pipe.robot.closure) | threshold: AINA's heuristic
      closure_reach_m: 0.015  # object: a pair engages within this of the object's width, each fingertip
      closure_squeeze_m: 0.005 # commanded this far inside its surface, released when the prediction opens by
      closure_release_m: 0.01 # this much (per fingertip; docs/closed-loop.md)
      hand_orientation_cost: 0.05 # IK prior towards the in-scene demo's retargeted hand at its press (0 = off; docs/closed-loop.md)
      hand_orientation_follows_object: false  # true: that prior turned by the object's observed yaw vs the in-scene demo's (no gain measured: docs/alignment-and-policy.md)
      start_object: grasp   # start=demo relative to: grasp (a pick and place's picked object, the toy; else the anchor)
                            # | anchor (the anchor prompt's object: the toy's bowl)
      videos: 2             # mp4s of the first episodes
      rerun_episodes: 3
      jobs: 2               # episodes in parallel processes (results do not depend on it)
      layout: ${layout}
  lerobot_training:       # the training set as a LeRobot dataset (v3), written by LeRobot 0.4.4 in .venv-lerobot
    fn: stages.lerobot_training:lerobot_training
    task_fields: [name, instruction]
    per: task
    inputs: [augment, {stage: align, roles: [in_the_wild]}, {stage: ingest}, {stage: rectify, roles: [in_the_wild]}]
    versions: [lerobot@requirements-lerobot.txt]
    params:
      glasses_view: rect_left  # in the wild: rect_left (the rectified left SLAM image, grey as RGB) | rgb (the Aria
                               # RGB image, where ingested: real recordings, or simulate.render_rgb=true) | none
      scene_cameras: true   # in scene: each RGB-D camera's colour image as a video
      vcodec: libsvtav1     # LeRobot's video codec (libsvtav1 | h264 | hevc)
  lerobot_robot:          # the robot replaying the training episodes (the replay stage's executions) as a LeRobot dataset
    fn: stages.lerobot_robot:lerobot_robot
    task_fields: [name, instruction]
    per: task
    inputs: [replay, augment]
    versions: [lerobot@requirements-lerobot.txt, mujoco]
    params:
      cameras: true         # the in-scene RGB-D pair's colour (front_left, front_right) re-rendered per step
      camera_px: [320, 240] # their video size (width, height; the in-scene recordings' 640 x 480 scaled)
      vcodec: ${stages.lerobot_training.params.vcodec}
