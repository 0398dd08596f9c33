# The cross-session profile (opt-in): objects learned in one session and recognised in another (new background,
# new light, another side shown), from few views, as CORe50's. Use it with `--config config/cross_session.yaml`
# (ocular bench accuracy, ocular demo, the node's config parameter); every key not set here keeps its default.
#
# Why these values (issue 11; README, "Accuracy"): ORB's keypoints on the crop upscaled by the object's size
# (about 160 px across) with OpenCV contrib's TEBLID-256 descriptor in place of ORB's, a looser distinctive-match
# ratio, the vote weighting each cue per query by how peaked its scores are, and each learned view also described
# mirrored (most hand-held objects are nearly mirror-symmetric: the side shown next time looks like the mirror image
# of the side learned). CORe50 cross session from one view, fused top-1 0.24 with the defaults, 0.43 with this
# profile (0.40 without the mirrored views); LM-O in one session keeps its level.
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
  mirror_views: true  # a learned view also keeps the ORB of its crop mirrored: a symmetric object's other side

matching:
  ratio: 0.85

vote:
  fusion: "confidence"
