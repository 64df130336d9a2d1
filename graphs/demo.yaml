# The demo: the built-in synthetic creature (no data needed) through the example-based
# pipeline of ebdt.yaml. Plain deformation transfer copies the source's bulging muscles
# and its twist onto the target; the example-based method restores the target's own
# creases from the examples at the key frames. Pictures and metrics compare the two with
# the creature's ground truth.
include: ebdt.yaml
nodes:
  creature:
    node: synthetic.creature
    params: {seed: 0, frames: 24}
  # The pipeline's inputs are the creature's outputs (aliases: no files to load).
  load_source_ref: creature.source_ref
  load_source: creature.source
  load_target: creature.target
  load_examples: creature.examples
  write:
    cache: persist                     # the demo keeps its OBJ files: a rerun writes them
    params: {folder: "${OUT}/frames"}  # out without formatting them again
  evaluate_dt:
    node: evaluate.truth
    inputs: {result: transfer, truth: creature.truth, reference: creature.target}
  evaluate_ebdt:
    node: evaluate.truth
    inputs: {result: contacts, truth: creature.truth, reference: creature.target}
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
    inputs: {result: contacts, reference: creature.target, examples: creature.examples}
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
      result: contacts
      target: creature.target
      truth: creature.truth
  picture_error_dt:
    node: render.error_heatmap
    params: {path: "${OUT}/error-dt.png", vmax: 0.012, up: z}
    inputs: {result: transfer, truth: creature.truth, target: creature.target}
  picture_error_ebdt:
    node: render.error_heatmap
    params: {path: "${OUT}/error-ebdt.png", vmax: 0.012, up: z}
    inputs: {result: contacts, truth: creature.truth, target: creature.target}
  picture_segmentation:
    node: render.segmentation
    params: {path: "${OUT}/segmentation.png", up: z}
    inputs: {target: creature.target, segmentation: segmentation}
