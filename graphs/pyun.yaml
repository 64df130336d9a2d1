# Example-based displacement blending (Pyun et al. 2003): the baseline of Chu & Lin 2009.
include: pose.yaml
nodes:
  blend:
    node: blend.displacement
    inputs:
      target: load_target
      key_transferred: transfer
      examples: load_examples
      segmentation: segmentation
      transferred: transfer
      weights: weights
  write:
    inputs: {frames: blend}
