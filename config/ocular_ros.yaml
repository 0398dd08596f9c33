# ROS 2 parameters of the ocular node, every one at its default (generated from ocular_skill/config.py
# by `python -m ocular_skill.ros.params --write`; tests/test_ros_params.py keeps them equal).
# Pass it with `--ros-args --params-file`; a partial copy is fine. `/**` matches any node name.
/**:
  ros__parameters:
    autostart: true  # walk through configure and activate by itself at start-up
    tree: ""  # behaviour tree YAML file the node ticks (empty: the shipped trees/ocular.yaml)
    config_file: ""  # ocular config YAML under the ROS parameters (empty: config/ocular.yaml)
    roi:  # 3D box around the hand and the matching 2D crop.
      half_size: [0.1, 0.1, 0.05]  # metres, x/y/z half-extents around the hand joint
      min_hand_confidence: 0.5  # hand joints below this confidence are not used
      drop_background: true  # drop points farther than the hand depth + background_margin
      background_margin: 0.03  # metres behind the hand joint kept (< half_size z, so the cut bites)
      drop_forearm: true  # drop points near the elbow->hand segment (the arm caused false matches)
      forearm_radius: 0.045  # metres around the elbow->hand segment treated as forearm
      forearm_keep: 0.04  # metres from the hand joint towards the elbow that are never dropped
      voxel_size: 0.01  # metres; 0 disables voxel downsampling
      min_points: 50  # a ROI with fewer 3D points (before downsampling) is invalid
      crop_min_side: 128  # px; smaller 2D crops are upscaled so ORB finds keypoints (0 disables)
      max_crop_side: 512  # px; longer crops shrink to it (1080p at 0.3 m: ~800 px; 640x480 from 1 m: <290; 0: off)
      mask_2d: true  # mask colour pixels whose depth is outside the 3D ROI
    orb:  # OpenCV ORB detector/extractor on the masked crop.
      nfeatures: 250  # maximum keypoints per view (500 matched no better on LM-O/CORe50 and ranks ~3x slower)
      scale_factor: 1.2  # pyramid decimation ratio
      nlevels: 8  # pyramid levels
      edge_threshold: 15  # px border without features (OpenCV default 31 finds none on small crops)
      patch_size: 15  # px patch of the oriented BRIEF descriptor
      fast_threshold: 10  # FAST corner threshold (OpenCV default 20; lower finds more on low texture)
      min_side: 0  # px; >0: detect on the grey crop upscaled so its shorter side is at least this (0: off)
      object_side: 0  # px; >0: upscaled (up to 3x) so the object's mask spans about this, not min_side (0: off)
      descriptor: "orb"  # teblid: OpenCV contrib's TEBLID-256 on the ORB keypoints
      mirror_views: false  # a learned view also keeps the ORB of its crop mirrored (a symmetric object's far side)
    colour:  # Hue-saturation (or CIELAB) histogram of the masked crop (texture-poor objects still have colour).
      hue_bins: 16  # bins over OpenCV hue 0..180
      saturation_bins: 8  # bins over saturation 0..256
      min_value: 30  # pixels darker than this (HSV value) are left out: their hue is noise
      grey_bins: 0  # >0: achromatic pixels (dark or unsaturated) counted in this many brightness bins instead
      grey_saturation: 25  # with grey_bins: pixels less saturated than this are achromatic
      space: "hsv"  # lab: L* x a* x b* grid, hue keys unused (wins across sessions, not in one)
      lightness_bins: 3  # with space lab: bins over L* 0..256 (8-bit OpenCV Lab)
      chroma_bins: 8  # with space lab: bins over each of a* and b* 0..256
    shape:  # 3D local descriptors on the ROI cloud.
      descriptor: "fpfh"  # pfh: own numpy PFH (125 bins); fpfh: Open3D (33 bins)
      normal_radius: 0.03  # metres, neighbourhood for normal estimation
      feature_radius: 0.03  # metres, neighbourhood for the descriptor
      max_neighbours: 40  # cap on neighbours per point (PFH is quadratic in them)
      min_neighbours: 5  # points with fewer neighbours (itself included) in feature_radius get no descriptor
      max_descriptors: 150  # describe at most this many points, spread over the ROI (0: all); bounds matching
      rate_hz: 15.0  # 3D descriptors run at most this often (the thesis measured ~15 Hz)
      interleave: true  # recognising: ORB computed with 3D on its ticks, matched with it on the next
      match_next_tick: true  # 3D descriptors reach recognition the tick after they are computed (not both in one)
    matching:  # Per-frame matching of each cue against every learned view.
      orb_matcher: "ivf"  # ivf: inverted file of all views; bruteforce: exact
      orb_probes: 8  # ivf: vocabulary leaves searched per query descriptor (more: closer to exact, slower)
      orb_words: 0  # ivf: vocabulary leaves (0: one per 48 stored descriptors, retrained as the store grows)
      lsh_table_number: 6  # FLANN LSH tables
      lsh_key_size: 12  # FLANN LSH key bits
      lsh_multi_probe_level: 1  # FLANN LSH multi-probe level
      ratio: 0.8  # ORB ratio test: nearest object's distance < ratio x the nearest other object's
      max_hamming: 64  # a match farther than this (of 256 bits) is discarded
      orb_min_score: 0.05  # below this share of matched query keypoints the ORB cue says unknown
      orb_min_evidence: 1.0  # ORB best must lead the second by this many std errors, (B-S)/sqrt(B+S) votes
      colour_metric: "bhattacharyya"  # histogram similarity
      colour_min_score: 0.5  # similarity (1 = identical) below which the colour cue says unknown
      shape_metric: "chi2"  # histogram distance for 3D nearest neighbours
      shape_checks: 32  # 3D: KD-forest leaves visited per histogram (more: nearer exact, slower; 0: exact search)
      shape_min_score: 0.1  # below this score (share of query descriptors voting) the 3D cue says unknown
      shape_ratio: 0.9  # a 3D descriptor votes if nearer than this times the nearest of any other object
      shape_max_distance: 0.0  # open-set limit, sqrt chi2 of unit-mass histograms (0.18 measured; 0: off)
      min_margin: 0.05  # best must beat the second best by this (relative) margin, else unknown
    vote:  # The decision over the last frames (the thesis' "system output"); weights are relative (see vote.py).
      window: 15  # per-frame predictions kept per cue (0.5 s at 30 Hz; thesis 30, for label fusion)
      weight_orb: 0.6  # thesis: w2d = 0.6 (weights are normalised over the cues with predictions)
      weight_shape: 0.4  # thesis: w3d = 0.4
      weight_colour: 0.4  # the colour cue's own weight (not in the thesis)
      adaptive: false  # set weights per object from its texture (FR031, never implemented in 2014)
      textured_keypoints: 100  # with adaptive: mean ORB keypoints per view at which ORB gets full weight
      min_confidence: 0.5  # winner needs this weighted share: one cue alone (ORB 0.43) is not enough
      min_margin: 0.1  # winner must lead the runner-up by this much, else unknown
      min_frames: 5  # fewer predictions than this in the window (all cues together): no decision yet
      fusion: "scores"  # labels: thesis; scores, confidence: vote.py
      calibration_folds: 5  # scores: folds of held-out learned views for weights and thresholds (0: none)
      calibration_max_views: 10  # held-out views per object at most (bounds the work after each store change)
      calibration_slack: 0.7  # per-object threshold = this x the median score of its held-out views
      calibration_sightings: 8  # sightings of a one-view object's crop stored with it, held out for the weights
      calibration_background: true  # calibrate in a low-priority worker process, not in the tick (tree only)
    gesture:  # LEARN (arm stretched to the camera) vs RECOGNISE (hand near the body).
      rule: "distance"  # thesis: hand-torso distance only
      learn_enter: 0.5  # metres hand-torso distance to enter LEARN (thesis: 0.5 m)
      learn_leave: 0.4  # metres below which LEARN is left (hysteresis)
      reference_distance: 1.5  # metres; thresholds scale with torso depth / this (0 disables scaling)
      min_scale: 0.8  # lower clamp of the distance scaling
      max_scale: 1.2  # upper clamp of the distance scaling
      straightness: 0.9  # with distance_and_straight: (shoulder->hand) / (upper arm + forearm) >= this
      debounce_frames: 5  # consecutive frames a new gesture must persist before it switches (5 = 1/6 s at 30 Hz)
      min_confidence: 0.5  # joint confidence needed to classify at all
      hand_loss_timeout: 1.0  # seconds (skeleton stamps) the held hand may be lost before another hand is used
      max_arm_length: 1.0  # metres shoulder->hand; longer is a tracking error, not evidence of a gesture
      max_reach: 1.5  # metres torso->hand; farther is a tracking error (shoulder offset + the longest arm)
      max_hand_speed: 10.0  # m/s between skeleton samples; faster is a tracking jump (a throw's peak ~10 m/s)
    learning:  # Timed multi-view learning cycles.
      views: 5  # views captured per object (the thesis ran 1, 5 and 10)
      view_interval: 1.0  # seconds between views, on the injected clock
      timeout: 30.0  # seconds; a cycle that cannot capture all views by then is aborted, nothing written
      min_points: 50  # a view needs at least this many 3D ROI points
      min_keypoints: 0  # and at least this many ORB keypoints (0: texture-poor objects are allowed)
      name_prefix: "object_"  # unnamed objects become object_<n>
    recognition:  # Publishing the decided object.
      publish_period: 0.5  # seconds between published answers (the thesis: ~1 s; 0.5 halves the wait)
      publish_early: true  # also publish as soon as the vote is decisive
      decisive_confidence: 0.7  # vote share that counts as decisive (0.71 = two of the three cues agree)
    intake:  # Taking frames from a source.
      max_age: 0.5  # seconds; older frames are stale and the intake fails
      max_skeleton_age: 0.5  # seconds between frame and skeleton stamps before the skeleton is dropped
      detect_frozen: true  # new stamps on the last pixels are a frozen driver (off: a noise-free sim camera)
    skeleton:  # Where the skeleton comes from: a body tracker, or the person and hand found in the depth image alone.
      source: "markers"  # markers/tf: a tracker (replay: the bag's); depth: from depth alone; auto: both
      min_depth: 0.8  # metres; the body's range starts here (an arm or object stretched nearer is joined)
      max_depth: 3.0  # metres; farther depth is background (the working range ends here)
      grid_width: 160  # cells; the depth image is subsampled to about this width (640x480 -> step 4)
      depth_jump: 0.05  # neighbouring cells further apart in depth than this share of their depth are separate
      drop_horizontal: true  # cells of horizontal surfaces (floor, table tops) split people from what they touch
      horizontal_angle: 30.0  # degrees between a cell's normal and camera_up within which it is horizontal
      camera_up: [0.0, -1.0, 0.0]  # the world's up in the camera optical frame
      min_area: 0.05  # square metres a region needs to be a person (a head and shoulders are ~0.1)
      torso_below_head: 0.6  # metres from the top of the head down to the torso joint (mid-trunk)
      torso_behind_surface: 0.07  # metres from the body's front surface back to the torso joint
      min_reach: 0.12  # metres a hand reaches out of the body (to the camera or past the shoulder) to count
      second_person: 0.3  # another person-shaped region this share of the person's area makes it ambiguous
      weak_factor: 0.4  # joint confidences are multiplied by this per weakness (two people, border, no torso)
    sync:  # Frames from image topics by header stamp (bag replay and the ROS node; messages/pairing.py).
      pair_tolerance: 0.02  # seconds; colour and depth further apart are no pair (CameraInfo may lead by this)
      skeleton_max_age: 0.5  # seconds; a frame takes the newest earlier skeleton, none when older than this
      tf_group_window: 0.005  # seconds; TF joint transforms of one body this close form one skeleton sample
      person: "closest"  # who to follow first: nearest or lowest id (then kept)
    store:  # Where learned objects live.
      directory: "~/.local/share/ocular_skill/objects"  # one .npz per object; created on first write
    ros:  # The ROS 2 node and plugin (ocular_skill.ros): input topics, their QoS, the tick rate (pairing: sync).
      rate_hz: 30.0  # tick rate of the node's timer; a tick longer than 1/rate_hz is counted, never queued
      color_topic: "/camera/color/image_raw"  # sensor_msgs/Image rgb8 or bgr8 (rgba8/bgra8 too)
      depth_topic: "/camera/depth/image_raw"  # sensor_msgs/Image 16UC1 mm or 32FC1 m, registered to colour
      camera_info_topic: "/camera/color/camera_info"  # sensor_msgs/CameraInfo of the colour camera
      skeleton_topic: "/body_tracking_data"  # visualization_msgs/MarkerArray (Azure Kinect body tracking)
      color_qos: "reliable"  # reliable kept the most frames here; best_effort for such drivers
      depth_qos: "reliable"  # as color_qos
      camera_info_qos: "reliable"  # as color_qos
      skeleton_qos: "reliable"  # as color_qos
      qos_depth: 10  # history depth of every subscription (5 lost more reliable frames than 10 here)
      stall_timeout: 1.0  # seconds without a message before a topic is reported stalled
      warn_period: 5.0  # seconds between repeats of one warning (per topic and reason)
