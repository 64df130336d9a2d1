# Example-based deformation transfer (Chu & Lin 2009): blend the examples' corrections
# of the deformation gradients (polar decomposition, exp/log of rotations, Eq. 7-8),
# then reconstruct the vertices from the refined gradients.
# Every blend takes these inputs and gives gradients, so a variant is one --set away:
# blend.node=blend.linear, blend.node=blend.displacement (pyun.yaml), blend.params.side=left.
include: pose.yaml
nodes:
  transfer:
    cache: recompute                   # the transferred frames are not kept once contacts'
                                       # are: the cache holds one copy of the animation
  blend:
    node: blend.polar_exp
    cache: recompute                   # gradients (9 numbers a face) are not kept once
    params: {side: right}              # contacts' vertices are
    inputs:
      target: load_target
      transferred: transfer          # the key frames are those of the examples
      examples: load_examples
      segmentation: segmentation
      weights: weights
  reconstruct:
    node: reconstruct.poisson
    cache: recompute                   # contacts' frames are kept: one copy of the animation
    inputs: {target: load_target, gradients: blend, placement: transfer}
  contacts:                          # the examples are key frames of the result, translation
    inputs:                            # included; planted contacts stay still in between
      result: reconstruct
      examples: load_examples
      weights: weights                 # the examples' offsets blend like their shapes
      segmentation: segmentation
  write:
    inputs: {frames: contacts}
