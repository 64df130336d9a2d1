"""``ebdt suggest-examples``: which source frames to sculpt as target examples.

Runs the front of the example-based graph (graphs/ebdt.yaml: correspondence, transfer,
segmentation, pose features) on the user's meshes, then ``examples.suggest``:
farthest-point sampling of the transferred target's pose features, starting from the
most extreme pose. A short explanation goes to stderr; the last stdout line is the K
frame numbers, separated by spaces, so that a script can read it::

    frames=$(ebdt suggest-examples --source-ref s0.obj --source 'anim/*.obj' \\
             --target t0.obj --count 3 | tail -n 1)
"""

from __future__ import annotations

import argparse
import dataclasses
import sys
from pathlib import Path
from typing import TYPE_CHECKING, Any

from ebdt.runner import cli

if TYPE_CHECKING:  # the graph and the scheduler are imported on use: `ebdt --help` is quick
    from ebdt.runner.graph import Graph

GRAPH = "ebdt"
"""The packaged graph whose pose features are sampled."""
NODE = "suggest"
"""Name of the ``examples.suggest`` node added to the graph."""


def add_command(commands: Any) -> None:
    """Add ``suggest-examples`` to the ``ebdt`` subcommands (called by ``app.cli.register``)."""
    p = commands.add_parser(
        "suggest-examples",
        help="which source frames to sculpt as target examples (farthest poses)",
        description=__doc__.split("\n\n")[0],
    )
    p.add_argument("--source-ref", required=True, metavar="S0", help="source reference mesh")
    p.add_argument("--source", required=True, metavar="GLOB", help="source frames, e.g. 'd/*.obj'")
    p.add_argument("--target", required=True, metavar="T0", help="target reference mesh")
    p.add_argument("--markers", metavar="FILE", help="marker file: correspondence.markers")
    p.add_argument("--count", type=int, default=3, metavar="K", help="frames to suggest (3)")
    cli.graph_options(p)
    cli.run_options(p, with_report=False)
    p.set_defaults(handler=_cmd_suggest)


def _overrides(args: argparse.Namespace) -> list[str]:
    """``--set`` strings: the graph's input paths, the markers and the suggest node (values
    as YAML that the graph reads back exactly: ``yaml12.format_value``)."""
    from ebdt.runner.yaml12 import format_value

    paths = {
        "load_source_ref.params.path": args.source_ref,
        "load_source.params.pattern": args.source,
        "load_target.params.path": args.target,
    }
    absolute = {k: str(Path(v).expanduser().absolute()) for k, v in paths.items()}
    sets = [f"{k}={format_value(v)}" for k, v in absolute.items()]
    if args.markers is not None:
        markers = format_value(str(Path(args.markers).expanduser().absolute()))
        sets += ["correspondence.node=correspondence.markers"]
        sets += [f"correspondence.params.markers={markers}"]
    sets += [f"{NODE}.node=examples.suggest", f"{NODE}.inputs.features=features"]
    sets += [f"{NODE}.params.count={args.count}"]
    return sets


def _check(args: argparse.Namespace) -> int:
    """Check the files and ``--count`` before any work; returns the number of frames.

    Raises
    ------
    cli.UsageError
        One line naming the option and the problem (exit status 2).
    """
    from ebdt.nodes import io

    for option in ("source_ref", "target", "markers"):
        value = getattr(args, option)
        if value is not None and not Path(value).expanduser().is_file():
            raise cli.UsageError(f"--{option.replace('_', '-')} {value}: file not found")
    try:
        numbers = io.read_frames(str(Path(args.source).expanduser().absolute()), lazy=True).numbers
    except (OSError, ValueError) as error:
        raise cli.UsageError(f"--source {args.source}: {error}") from None
    selection = cli.frame_selection(args)
    if selection is not None:
        numbers = [n for n in numbers if n in selection]
    if not 1 <= args.count <= len(numbers):
        raise cli.UsageError(
            f"--count {args.count}: must be between 1 and the number of source frames "
            f"({len(numbers)})"
        )
    return len(numbers)


def _front(graph: Graph) -> Graph:
    """``graph`` restricted to the suggest node and what it depends on, writing nothing."""
    names = {NODE, *graph.upstream(NODE)}
    nodes = {n: v for n, v in graph.nodes.items() if n in names}
    return dataclasses.replace(graph, nodes=nodes, outputs={})


def _cmd_suggest(args: argparse.Namespace) -> int:
    """``ebdt suggest-examples``: the explanation on stderr, the frames on the last line."""
    from ebdt.nodes.examples import suggest_frames
    from ebdt.runner.graph import load_graph
    from ebdt.runner.scheduler import run

    count = _check(args)
    graph = _front(load_graph(GRAPH, [*_overrides(args), *args.set], missing_ok=True))
    result = run(
        graph,
        cache=None if args.no_cache else args.cache,
        frames=cli.frame_selection(args),
        backend=args.backend,
        jobs=args.jobs,
        scheduler=args.scheduler,
        progress=False if args.quiet else None,
        adaptive=args.adaptive,
    )
    chosen = [int(k) for k in result.value(NODE)]
    order, distance = suggest_frames(result.value("features"), args.count)
    features = graph.nodes["features"].variant
    patches = result.value("segmentation").count
    err = sys.stderr
    print(
        f"suggest-examples: {args.count} of {count} source frames, by farthest-point sampling "
        f"of the transferred target's pose features ({features}, {patches} patches):",
        file=err,
    )
    for k, (frame, d) in enumerate(zip(order, distance, strict=True)):
        why = "the most extreme pose" if k == 0 else "the pose farthest from those before"
        print(f"  frame {frame}: {why} (distance {d:.3g})", file=err)
    print(
        "Sculpt the target in the pose plain transfer gives it at these frames, then run "
        "ebdt transfer --method ebdt --examples DIR (files named frame_NNN.obj) or "
        "--example N=PATH.",
        file=err,
    )
    if sorted(order) != chosen:  # pragma: no cover - the node and the explanation agree
        raise RuntimeError(f"examples.suggest gave {chosen}, the explanation {sorted(order)}")
    print(" ".join(str(k) for k in chosen))
    return 0
