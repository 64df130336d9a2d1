# The example machinery shared by the example-based methods (Chu & Lin 2009 §5.1):
# target examples at key frames, near-rigid patches, quaternion pose features, and
# Gaussian RBF weights of the key frames per patch.
include: base.yaml
nodes:
  load_examples:
    node: io.load_frames               # files named by the frame they match: frame_012.obj
  segmentation:
    node: segmentation.deformation_distance
    inputs: {target: load_target, transferred: transfer}
  features:
    node: parameterize.patch_rotations
    inputs: {target: load_target, segmentation: segmentation, transferred: transfer}
  weights:
    node: weights.rbf
    inputs: {features: features, examples: load_examples}
