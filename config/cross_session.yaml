# The cross-session profile (opt-in): objects learned in one session and recognised in another (new background,
# new light, another side shown), from few views, as CORe50's. Use it with `--config config/cross_session.yaml`
# (ocular bench accuracy, ocular demo, the node's config parameter); every key not set here keeps its default.
#
# Why these values (issue 11; README, "Accuracy"): ORB's keypoints on the crop upscaled by the object's size
# (about 160 px across) with OpenCV contrib's TEBLID-256 descriptor in place of ORB's, a looser distinctive-match
# ratio, and the vote weighting each cue per query by how peaked its scores are. CORe50 cross session from one
# view, fused top-1 0.24 with the defaults, 0.39 with this profile (short of the 0.40 target); LM-O in one session
# keeps its level.
# It costs the tick: ORB extraction 2.6-4 ms a crop instead of 0.8-1.1, and four times the keypoints to match.
# TEBLID is in OpenCV's contrib modules, which the skill's OpenCV dependency (opencv-contrib-python-headless) has.
# Objects learned under one orb.descriptor cannot be recognised under the other: delete them and learn them again.

orb:
  nfeatures: 500
  edge_threshold: 31
  patch_size: 31
  fast_threshold: 5
  object_side: 160
  descriptor: "teblid"

matching:
  ratio: 0.85

vote:
  fusion: "confidence"
