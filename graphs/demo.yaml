# The demo: the built-in synthetic creature (no data needed). Plain deformation transfer
# copies the source's bulging muscles and its twist onto the target; the example-based
# method restores the target's own creases from the examples at the key frames.
nodes:
  creature:
    node: synthetic.creature
    params: {seed: 0, frames: 24}
  correspondence:
    node: correspondence.identity
    inputs: {source: creature.source_ref, target: creature.target}
  transfer:
    node: transfer.sumner
    inputs:
      source_ref: creature.source_ref
      source: creature.source
      target: creature.target
      correspondence: correspondence.correspondence
  segmentation:
    node: segmentation.deformation_distance
    inputs: {target: creature.target, transferred: transfer}
  features:
    node: parameterize.patch_rotations
    inputs: {target: creature.target, segmentation: segmentation, transferred: transfer}
  weights:
    node: weights.rbf
    inputs: {features: features, examples: creature.examples}
  blend:
    node: blend.polar_exp
    params: {side: right}
    inputs:
      target: creature.target
      key_transferred: transfer
      examples: creature.examples
      segmentation: segmentation
      transferred: transfer
      weights: weights
  reconstruct:
    node: reconstruct.poisson
    inputs: {target: creature.target, gradients: blend, placement: transfer}
  evaluate_dt:
    node: evaluate.truth
    inputs: {result: transfer, truth: creature.truth, reference: creature.target}
  evaluate_ebdt:
    node: evaluate.truth
    inputs: {result: reconstruct, truth: creature.truth, reference: creature.target}
  write:
    node: io.write_frames
    params: {folder: "${OUT}/frames", format: obj}
    inputs: {frames: reconstruct, mesh: creature.target}
  write_metrics_dt:
    node: io.write_metrics
    params: {path: "${OUT}/metrics-dt.json"}
    inputs: {metrics: evaluate_dt}
  write_metrics_ebdt:
    node: io.write_metrics
    params: {path: "${OUT}/metrics-ebdt.json"}
    inputs: {metrics: evaluate_ebdt}
  quality:
    node: evaluate.quality
    inputs: {result: reconstruct, reference: creature.target, examples: creature.examples}
  write_quality:
    node: io.write_metrics
    params: {path: "${OUT}/quality-ebdt.json"}
    inputs: {metrics: quality}
  picture_comparison:
    node: render.comparison
    params: {path: "${OUT}/comparison.png", columns: 4, up: z}
    inputs:
      source: creature.source
      source_mesh: creature.source_ref
      transferred: transfer
      result: reconstruct
      target: creature.target
      truth: creature.truth
  picture_error_dt:
    node: render.error_heatmap
    params: {path: "${OUT}/error-dt.png", vmax: 0.012, up: z}
    inputs: {result: transfer, truth: creature.truth, target: creature.target}
  picture_error_ebdt:
    node: render.error_heatmap
    params: {path: "${OUT}/error-ebdt.png", vmax: 0.012, up: z}
    inputs: {result: reconstruct, truth: creature.truth, target: creature.target}
  picture_segmentation:
    node: render.segmentation
    params: {path: "${OUT}/segmentation.png", up: z}
    inputs: {target: creature.target, segmentation: segmentation}
