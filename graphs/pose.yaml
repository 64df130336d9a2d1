# The example machinery shared by the example-based methods (Chu & Lin 2009 §5.1):
# target examples at key frames, near-rigid patches, quaternion pose features, and
# Gaussian RBF weights of the key frames per patch. The features are joint-like
# (parameterize.relative_rotations: each neighbour's rotation relative to the patch, plus
# 0.3 x the patch's own), which generalize better than the paper's absolute rotations
# (bench/truth.py's held-out seeds); --set features.node=parameterize.patch_rotations
# gives the paper's. The RBF width beta of each patch is the one whose weights best
# reproduce every frame's own features from the key frames' (beta_rule: frames; spread, the
# seed's automatic beta, and loo, leave one key out, measured worse).
include: base.yaml
nodes:
  load_examples:
    node: io.load_frames               # files named by the frame they match: frame_012.obj,
    cache: memory                      # with the target's faces; a few frames, read again
    inputs: {reference: load_target}   # from the files rather than copied into the cache
  segmentation:
    node: segmentation.deformation_distance
    inputs: {target: load_target, transferred: transfer}
  features:
    node: parameterize.relative_rotations
    inputs: {target: load_target, segmentation: segmentation, transferred: transfer}
  weights:
    node: weights.rbf
    params: {beta_rule: frames}        # per-patch beta that best reproduces every frame's
    inputs: {features: features, examples: load_examples}  # features (bench/truth.py)
