# Deformation transfer from files: a source reference mesh, a source animation (one
# file per frame) and a target reference mesh. Set the paths on the command line, e.g.
#   ebdt run dt --set load_source_ref.params.path=cat-reference.obj \
#               --set load_source.params.pattern='cat-*.obj' \
#               --set load_target.params.path=lion-reference.obj --out lion
# or use `ebdt transfer`, which does exactly that. The last step, `contacts`, keeps still
# what stays still in the source (a planted foot) and the pinned vertices.
nodes:
  load_source_ref:
    node: io.load_mesh
    inputs: {frame: load_target}       # the source in the target's up axis and units
  load_source:
    node: io.load_frames
    cache: recompute                   # reading the files again is cheaper than a copy
    inputs: {reference: load_source_ref}  # frame files must have its faces
  load_target:
    node: io.load_mesh
  correspondence:
    node: correspondence.identity      # same connectivity; correspondence.markers otherwise
    inputs: {source: load_source_ref, target: load_target}
  transfer:
    node: transfer.sumner
    cache: recompute                   # contacts' frames are kept: one copy of the animation
    params: {anchor: centroid}
    inputs:
      source_ref: load_source_ref
      source: load_source
      target: load_target
      correspondence: correspondence.correspondence
  contacts:
    node: contacts.auto                # what stays still in the source stays still on the
    inputs:                            # target (and pins); contacts.none: the result as is
      source_ref: load_source_ref
      source: load_source
      target: load_target
      correspondence: correspondence.correspondence
      result: transfer
  write:
    node: io.write_frames
    cache: recompute                   # formatting the files again beats storing them
    params: {folder: "${OUT}", format: obj}
    inputs: {frames: contacts, mesh: load_target}
