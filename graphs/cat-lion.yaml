# Sumner's cat -> lion (shared data): marker-driven correspondence, then plain
# deformation transfer. Our lion-0k should reproduce Sumner's published lion-0k.obj.
include: dt.yaml
nodes:
  load_source_ref:
    params: {path: "${EBDT_DATA}/sumner/cat-poses/cat-reference.obj"}
  load_source:
    params: {pattern: "${EBDT_DATA}/sumner/cat-poses/cat-0*.obj"}
  load_target:
    params: {path: "${EBDT_DATA}/sumner/lion-poses/lion-reference.obj"}
  correspondence:
    node: correspondence.markers
    params: {markers: "${EBDT_DATA}/sumner/markers-cat-lion.txt"}
  load_reference_result:
    node: io.load_frames
    params: {pattern: "${EBDT_DATA}/sumner/lion-poses/lion-0*.obj"}
    inputs: {reference: load_target}
  evaluate:
    node: evaluate.truth
    inputs: {result: transfer, truth: load_reference_result, reference: load_target}
  write_metrics:
    node: io.write_metrics
    params: {path: "${OUT}/metrics.json"}
    inputs: {metrics: evaluate}
