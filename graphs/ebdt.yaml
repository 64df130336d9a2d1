# Example-based deformation transfer (Chu & Lin 2009): blend the examples' corrections
# of the deformation gradients (polar decomposition, exp/log of rotations, Eq. 7-8),
# then reconstruct the vertices from the refined gradients.
# Variants one --set away: blend.node=blend.linear, blend.params.side=left.
include: pose.yaml
nodes:
  blend:
    node: blend.polar_exp
    params: {side: right}
    inputs:
      target: load_target
      key_transferred: transfer
      examples: load_examples
      segmentation: segmentation
      transferred: transfer
      weights: weights
  reconstruct:
    node: reconstruct.poisson
    inputs: {target: load_target, gradients: blend, placement: transfer}
  write:
    inputs: {frames: reconstruct}
