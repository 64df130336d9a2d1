"""YAML graphs: loading, includes, ``--set`` overrides and validation before any work.

A graph file::

    description: what it is for   # optional, shown by `ebdt show`
    include: base.yaml            # optional (or a list); relative to this file; this
                                  # file's keys deep-merge over the included graph
    frames: "1:48"                # optional frame selection: "start:stop[:step]"
                                  # (inclusive), a number, or a list of numbers, kept as
                                  # a range (``FrameSelection``); per-frame nodes run on
                                  # these frames only (whole nodes see what their inputs
                                  # hold)
    nodes:
      transfer:
        node: transfer.sumner     # registered name (``ebdt nodes``)
        params: {anchor: centroid}
        inputs: {source_ref: load_src_ref, source: load_src.out, target: target.mesh}
    outputs:                      # optional: node outputs to report by name
      result: reconstruct

``port: other`` wires the single output of ``other`` (naming the port is required when it
has several), ``port: other.port`` a named output.

Graph files and ``--set`` values are read by one parser (``yaml12``): YAML 1.2 numbers
(``1e-3`` is a float), at most ``yaml12.MAX_NODES`` values with aliases expanded, nested
at most ``yaml12.MAX_DEPTH`` deep.

String parameters expand ``${OUT}`` (the run's output folder), any environment
variable that is set, and the variables whose defaults applications declare
(``ebdt.variables`` entry points, e.g. the mesh app's ``${EBDT_DATA}``); any other ``$``
is kept as a character. Relative ``InputFile`` / ``InputGlob`` parameters resolve against
the folder of the YAML file that set them (the current directory for ``--set``); relative
``OutputPath`` parameters resolve against the output folder.

When a node's variant changes (``node:`` in an including file, or ``--set x.node=...``),
the parameters and inputs it inherited that the new variant does not declare are dropped
instead of being reported as unknown; the including file's own keys are always checked.

Every problem is a ``GraphError`` naming the file and line (or the ``--set`` argument).
"""

from __future__ import annotations

import os
from collections.abc import Iterable, Mapping
from pathlib import Path
from typing import Any

from ebdt.runner.graph_compose import (
    apply_override,
    from_dict,
    packaged_graphs,
    read_with_includes,
    resolve_graph_path,
)
from ebdt.runner.graph_model import Graph, GraphError, GraphNode, Where, Wire
from ebdt.runner.graph_params import coerce, describe, expand_vars, parse_frames
from ebdt.runner.graph_validate import VALUE_NODE, validate


def load_graph(
    path: str | os.PathLike[str] | Mapping[str, Any],
    overrides: Iterable[str] = (),
    *,
    out: str | os.PathLike[str] | None = None,
    missing_ok: bool = False,
    values: Mapping[str, Any] | None = None,
) -> Graph:
    """Read, merge, override and validate a graph; raises ``GraphError`` on any problem.

    Parameters
    ----------
    path : a YAML file, the name of a packaged graph (``demo`` -> graphs/demo.yaml), or
        the graph itself as a dict (as its YAML would read; ``include:`` names a packaged
        graph or a file relative to the current directory)
    overrides : ``--set`` strings, applied in order before validation
    out : the run's output folder (``${OUT}``; base of relative OutputPath parameters);
        default the current directory
    missing_ok : list required parameters left unset in ``Graph.missing`` instead of
        raising (to show or inspect a packaged graph without its input files)
    values : in-memory inputs: ``{node name: value}`` makes that node give ``value``
        instead of computing it (keeping its output type, so the wiring is still
        checked); a node with several outputs takes ``{port: value}``. ``Frames`` ports
        take a ``Frames``, a ``{frame: value}`` dict or a list (frames 0, 1, ...).
    """
    if isinstance(path, Mapping):
        file = Path.cwd() / "<dict>"
        doc, files = from_dict(path, file)
    else:
        file = resolve_graph_path(path)
        doc, files = read_with_includes(file)
    for text in overrides:
        apply_override(doc, text)
    out_folder = Path(out if out is not None else ".").resolve()
    graph = validate(doc, file, out_folder, missing_ok, dict(values or {}))
    graph.files = files
    return graph


__all__ = [
    "VALUE_NODE",
    "Graph",
    "GraphError",
    "GraphNode",
    "Where",
    "Wire",
    "coerce",
    "describe",
    "expand_vars",
    "load_graph",
    "packaged_graphs",
    "parse_frames",
    "resolve_graph_path",
]
