"""The ``ebdt`` command line.

Exit status: 0 success; 1 a node failed (``FrameError`` / ``NodeError``: node, frame and
input files are named; set ``EBDT_DEBUG=1`` for the traceback); 2 a graph error
(``FILE:LINE: message``) or bad command-line usage; 130 interrupted (finished results stay
cached).
"""

from __future__ import annotations

import argparse
import json
import os
import re
import sys
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

from ebdt.runner import node as node_api
from ebdt.runner import plugins
from ebdt.runner.cache import Cache
from ebdt.runner.graph import Graph, GraphError, describe, load_graph, parse_frames
from ebdt.runner.report import draw_graph, write_report, written_files
from ebdt.runner.scheduler import BACKENDS, RunError, RunResult, format_summary, run
from ebdt.runner.types import Frames

DEFAULT_CACHE = ".ebdt-cache"

# How `ebdt transfer` options become `--set` overrides of the packaged graph
# `<method>.yaml`. `{}` is replaced by the option's value as YAML (JSON-quoted).
# `--example N=PATH` (repeatable) becomes one mapping {N: PATH, ...} for io.load_frames'
# `files` parameter, so the files may have any names.
TRANSFER_OVERRIDES: dict[str, list[str]] = {
    "source_ref": ["load_source_ref.params.path={}"],
    "source": ["load_source.params.pattern={}"],
    "target": ["load_target.params.path={}"],
    "examples": ["load_examples.params.pattern={}"],
    "example": ["load_examples.params.files={}"],
    "markers": ["correspondence.node=correspondence.markers", "correspondence.params.markers={}"],
    "out": ["write.params.folder={}"],
    "format": ["write.params.format={}"],
    "fps": ["write.params.fps={}"],
}
TRANSFER_METHODS = ("dt", "ebdt", "pyun")
MIN_EXAMPLES = 2
"""Fewest target examples the example-based methods accept (ebdt, pyun)."""


class UsageError(Exception):
    """Bad command-line usage (exit status 2)."""


def main(argv: Sequence[str] | None = None) -> None:
    """Entry point of the ``ebdt`` console script."""
    parser = _parser()
    args = parser.parse_args(argv)
    if not getattr(args, "command", None):
        parser.print_help(sys.stderr)
        raise SystemExit(2)
    try:
        status = args.handler(args)
    except GraphError as error:
        print(error, file=sys.stderr)
        status = 2
    except UsageError as error:
        print(f"ebdt {args.command}: {error}", file=sys.stderr)
        status = 2
    except RunError as error:
        if error.summary and not getattr(args, "quiet", False):
            print(
                format_summary(error.summary, explain=getattr(args, "explain", False)),
                file=sys.stderr,
            )
        print(f"error: {error}", file=sys.stderr)
        if os.environ.get("EBDT_DEBUG") and error.details:
            print(error.details, file=sys.stderr)
        status = 1
    except OSError as error:  # the cache or output folder cannot be written, a file is gone
        print(f"error: {error}", file=sys.stderr)
        status = 1
    except KeyboardInterrupt:
        print("interrupted: finished results are cached; run again to resume", file=sys.stderr)
        status = 130
    raise SystemExit(status or 0)


# --------------------------------------------------------------------------------------
# Arguments


def _parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog="ebdt",
        description="Example-based deformation transfer as a memoizing node graph.",
        epilog="examples:\n"
        "  ebdt demo                                  the built-in synthetic creature\n"
        "  ebdt run ebdt --set blend.node=blend.linear --explain\n"
        "  ebdt transfer --source-ref s0.obj --source 'anim/*.obj' --target t0.obj "
        "--out out\n"
        "  ebdt nodes blend                           what the blend variants take\n\n"
        "exit status: 0 ok, 1 a node failed, 2 a graph or usage error, 130 interrupted",
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    commands = parser.add_subparsers(dest="command", metavar="COMMAND")

    p = commands.add_parser("run", help="run a graph (YAML file or packaged graph name)")
    p.add_argument("graph", help="YAML file, or a packaged graph name (demo, dt, ebdt, ...)")
    _graph_options(p)
    _run_options(p)
    p.set_defaults(handler=_cmd_run)

    p = commands.add_parser("validate", help="check a graph without running it")
    p.add_argument("graph")
    _graph_options(p)
    p.set_defaults(handler=_cmd_validate)

    p = commands.add_parser("nodes", help="list the registered nodes (ports, parameters)")
    p.add_argument("name", nargs="?", help="a node name, or a stage prefix like 'blend'")
    p.set_defaults(handler=_cmd_nodes)

    p = commands.add_parser("show", help="print a graph's nodes, variants and wiring")
    p.add_argument("graph")
    _graph_options(p)
    p.add_argument("--png", metavar="PATH", help="also draw the DAG into a PNG file")
    p.set_defaults(handler=_cmd_show)

    p = commands.add_parser("cache", help="inspect or clean the cache folder")
    p.add_argument("action", choices=("info", "clear", "prune"))
    p.add_argument("--cache", default=DEFAULT_CACHE, metavar="DIR", help="cache folder")
    p.add_argument("--older-than", type=float, metavar="DAYS", help="prune: unused for DAYS")
    p.add_argument(
        "--keep-runs",
        type=int,
        metavar="N",
        help="prune: delete entries no run among the last N used (default 10 when no "
        "--older-than is given)",
    )
    p.add_argument("--json", action="store_true", help="info: print JSON")
    p.set_defaults(handler=_cmd_cache)

    p = commands.add_parser("demo", help="run the built-in demo (synthetic creature)")
    _graph_options(p)
    _run_options(p, out_default="ebdt-demo")
    p.set_defaults(handler=_cmd_demo)

    p = commands.add_parser("transfer", help="transfer a source animation onto a target")
    p.add_argument("--source-ref", required=True, metavar="S0", help="source reference mesh")
    p.add_argument("--source", required=True, metavar="GLOB", help="source frames, e.g. 'd/*.obj'")
    p.add_argument("--target", required=True, metavar="T0", help="target reference mesh")
    p.add_argument(
        "--method",
        choices=TRANSFER_METHODS,
        default=None,
        help="default: dt, or ebdt when examples are given (ebdt and pyun need at least "
        f"{MIN_EXAMPLES}; dt refuses examples rather than ignore them)",
    )
    p.add_argument(
        "--examples",
        metavar="DIR|GLOB",
        help="target example poses: a folder or a glob of files numbered by their names "
        "(key_012.obj is the example of source frame 12)",
    )
    p.add_argument(
        "--example",
        action="append",
        default=[],
        metavar="N=PATH",
        help="target example for source frame N, any file name (repeatable)",
    )
    p.add_argument("--markers", metavar="FILE", help="marker file: correspondence.markers")
    p.add_argument("--format", choices=("obj", "npz", "ply", "pc2", "glb"), default=None)
    p.add_argument(
        "--fps", type=float, default=None, help="frames per second of a glb (default 24)"
    )
    _graph_options(p)
    _run_options(p, out_required=True)
    p.set_defaults(handler=_cmd_transfer)
    return parser


def _graph_options(p: argparse.ArgumentParser) -> None:
    p.add_argument(
        "--set",
        action="append",
        default=[],
        metavar="KEY=VALUE",
        help="override: NODE.node=NAME, NODE.params.P=VALUE, NODE.inputs.PORT=SRC, "
        "frames=SEL, outputs.NAME=NODE[.PORT] (printed after the run)",
    )


def _run_options(
    p: argparse.ArgumentParser, *, out_default: str = ".", out_required: bool = False
) -> None:
    p.add_argument("--frames", metavar="SEL", help="frame selection: 1:48, 5, [1,4,9]")
    p.add_argument(
        "--jobs",
        "-j",
        type=_positive,
        default=None,
        metavar="N",
        help="parallel workers (default: number of CPUs)",
    )
    p.add_argument(
        "--backend",
        choices=BACKENDS,
        default="loky",
        help="where per-frame nodes run (default loky: worker processes)",
    )
    p.add_argument("--scheduler", metavar="ADDRESS", help="dask scheduler (--backend dask)")
    p.add_argument(
        "--no-adaptive",
        dest="adaptive",
        action="store_false",
        help="always use worker processes (loky/dask), even when timing the first frame "
        "says running in-process is faster",
    )
    group = p.add_mutually_exclusive_group()
    group.add_argument(
        "--cache",
        default=DEFAULT_CACHE,
        metavar="DIR",
        help=f"cache folder (default {DEFAULT_CACHE})",
    )
    group.add_argument("--no-cache", action="store_true", help="keep results in memory only")
    if out_required:
        p.add_argument("--out", required=True, metavar="DIR", help="output folder")
    else:
        p.add_argument(
            "--out",
            default=out_default,
            metavar="DIR",
            help=f"output folder, ${{OUT}} in graphs (default {out_default})",
        )
    p.add_argument(
        "--report",
        metavar="DIR",
        default=None,
        help="write a self-contained HTML report of the run to DIR/index.html"
        + (" (default OUT/report)" if out_default == "ebdt-demo" else ""),
    )
    p.add_argument("--explain", action="store_true", help="say why each node was recomputed")
    p.add_argument("--summary-json", metavar="PATH", help="write the run summary as JSON")
    p.add_argument("--quiet", "-q", action="store_true", help="no progress, no summary table")


def _positive(text: str) -> int:
    try:
        value = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected a positive integer, got {text!r}") from None
    if value < 1:
        raise argparse.ArgumentTypeError(f"expected a positive integer, got {text!r}")
    return value


# --------------------------------------------------------------------------------------
# Commands


def _cmd_run(args: argparse.Namespace) -> int:
    graph = load_graph(args.graph, args.set, out=args.out)
    result = _execute(graph, args)
    files = _written(result)
    if files and not args.quiet:
        print("files:", file=sys.stderr)
        for line in _file_listing(files):
            print(f"  {line}", file=sys.stderr)
    _report(result, args.report, quiet=args.quiet)
    return 0


def _report(result: RunResult, folder: str | None, *, quiet: bool, title: str = "") -> None:
    """Write the run's HTML report into ``folder`` (nothing when it is None)."""
    if folder is None:
        return
    index = write_report(result, folder, title=title or None)
    if not quiet:
        print(f"report: {index}", file=sys.stderr)


def _cmd_demo(args: argparse.Namespace) -> int:
    graph = load_graph("demo", args.set, out=args.out)
    result = _execute(graph, args)
    report = args.report or str(Path(args.out) / "report")
    _report(result, report, quiet=True, title="ebdt demo: the synthetic creature")
    print(f"demo results in {Path(args.out).resolve()}:")
    for line in _file_listing(_written(result)):
        print(f"  {line}")
    print(f"  report: {Path(report).resolve() / 'index.html'}")
    return 0


def _file_listing(files: Sequence[str]) -> list[str]:
    """Files for people: one line per file, or per folder when it holds more than 8."""
    folders: dict[str, list[str]] = {}
    for file in sorted(files):
        folders.setdefault(os.path.dirname(file), []).append(os.path.basename(file))
    lines = []
    for folder, names in folders.items():
        if len(names) > 8:
            lines.append(f"{folder}/  {len(names)} files ({names[0]} .. {names[-1]})")
        else:
            lines += [os.path.join(folder, n) for n in names]
    return lines


def _cmd_transfer(args: argparse.Namespace) -> int:
    """``ebdt transfer``: the packaged graph of ``--method``, its paths set from options.

    Everything that can be checked from the files is checked before any node runs
    (exit status 2, one line naming the file and frame): the example-based methods need
    at least ``MIN_EXAMPLES`` examples, each at a frame the source has (and that
    ``--frames`` selects), each with the target's vertex count. ``--method dt`` with
    examples is refused rather than ignoring them silently.
    """
    given = bool(args.examples or args.example)
    method = args.method or ("ebdt" if given else "dt")
    if args.example and args.examples:
        raise UsageError("give --examples GLOB or --example N=PATH, not both")
    if method == "dt" and given:
        raise UsageError(
            "--method dt uses no examples and would ignore them; "
            "choose --method ebdt or pyun, or drop --examples/--example"
        )
    if method != "dt" and not given:
        raise UsageError(
            f"--method {method} needs at least {MIN_EXAMPLES} target examples "
            "(--examples GLOB or --example N=PATH, repeated)"
        )
    values: dict[str, Any] = {
        "source_ref": args.source_ref,
        "source": args.source,
        "target": args.target,
        "examples": args.examples,
        "markers": args.markers,
        "out": args.out,
        "format": args.format,
        "fps": args.fps,
    }
    for option in ("source_ref", "source", "target", "examples", "markers", "out"):
        if values[option] is not None:
            values[option] = str(Path(values[option]).expanduser().absolute())
    if values["examples"] is not None and Path(values["examples"]).is_dir():
        values["examples"] = _mesh_files(Path(values["examples"]))
    examples: dict[int, str] = {}
    if args.example:
        for item in args.example:
            number, sep, path = item.partition("=")
            if not sep or not re.fullmatch(r"\s*-?\d+\s*", number) or not path:
                raise UsageError(f"--example expects N=PATH, got {item!r}")
            if int(number) in examples:
                raise UsageError(
                    f"--example {item}: frame {int(number)} already has {examples[int(number)]}"
                )
            examples[int(number)] = str(Path(path).expanduser().absolute())
        values["example"] = examples
    _check_transfer(values, examples, method, _frame_selection(args))
    overrides = []
    for option, templates in TRANSFER_OVERRIDES.items():
        value = values.get(option)
        if value is None:
            continue
        if isinstance(value, dict):  # a YAML flow mapping with integer keys
            text = "{" + ", ".join(f"{k}: {json.dumps(v)}" for k, v in value.items()) + "}"
        else:
            text = json.dumps(value)
        for template in templates:
            overrides.append(template.format(text) if "{}" in template else template)
    graph = load_graph(method, [*overrides, *args.set], out=args.out)
    result = _execute(graph, args)
    _report(result, args.report, quiet=args.quiet, title=f"ebdt transfer --method {method}")
    print(f"{method}: results in {Path(args.out).resolve()}:")
    for line in _file_listing(_written(result)):
        print(f"  {line}")
    return 0


def _mesh_files(folder: Path) -> list[str]:
    """The frame files (OBJ / PLY / OFF) directly in ``folder``, sorted."""
    from ebdt.nodes.io import FRAME_SUFFIXES

    files = sorted(str(p) for p in folder.iterdir() if p.suffix.lower() in FRAME_SUFFIXES)
    if not files:
        raise UsageError(f"--examples {folder}: no {'/'.join(FRAME_SUFFIXES)} files in it")
    return files


def _check_transfer(
    values: Mapping[str, Any],
    examples: Mapping[int, str],
    method: str,
    selection: list[int] | None,
) -> None:
    """Check ``ebdt transfer``'s files before running; ``UsageError`` names file and frame.

    Reads the source frames' numbers (not their vertices), the target's vertex count and
    each example's vertices.
    """
    from ebdt.nodes import io  # the transfer command is about meshes; the runner is not

    try:
        source = io.read_frames(values["source"], lazy=True).numbers
    except (OSError, ValueError) as error:  # missing files, unnumbered names, bad formats
        raise UsageError(f"--source {values['source']}: {error}") from None
    if values["examples"] is not None:
        try:
            numbered = io.frame_numbers(io.expand_paths(values["examples"]))
        except (OSError, ValueError) as error:
            given = values["examples"]
            label = given if isinstance(given, str) else str(Path(given[0]).parent)
            raise UsageError(
                f"--examples {label}: {error}; or number them explicitly with --example N=PATH"
            ) from None
        examples = {n: str(p) for n, p in numbered.items()}
    for number, path in examples.items():
        if not Path(path).is_file():
            raise UsageError(f"example {path} (frame {number}): file not found")
    if method == "dt":
        return
    if len(examples) < MIN_EXAMPLES:
        listed = ", ".join(f"{p} (frame {n})" for n, p in examples.items())
        raise UsageError(
            f"--method {method} needs at least {MIN_EXAMPLES} target examples, got "
            f"{len(examples)}: {listed}"
        )
    span = _span(source)
    for number, path in examples.items():
        if number not in source:
            raise UsageError(
                f"example {path} is for frame {number}, but the source has no frame {number} "
                f"(source frames: {span})"
            )
        if selection is not None and number not in selection:
            raise UsageError(
                f"example {path} is for frame {number}, which --frames does not select "
                f"(selected: {_span(selection)}); key frames must be transferred"
            )
    try:
        count = len(io.read_vertices(values["target"]))
    except (OSError, ValueError) as error:
        raise UsageError(f"target {values['target']}: {error}") from None
    for number, path in examples.items():
        try:
            example = len(io.read_vertices(path))
        except (OSError, ValueError) as error:
            raise UsageError(f"example {path} (frame {number}): {error}") from None
        if example != count:
            raise UsageError(
                f"example {path} (frame {number}) has {example} vertices, but the target "
                f"{values['target']} has {count}"
            )


def _span(numbers: Sequence[int]) -> str:
    return repr(Frames(dict.fromkeys(numbers)))[7:-1]


def _frame_selection(args: argparse.Namespace) -> list[int] | None:
    """The ``--frames`` selection, or None."""
    if not getattr(args, "frames", None):
        return None
    try:
        text = args.frames.strip()
        return parse_frames(_scalar(text) if text.startswith("[") else text)
    except ValueError as error:
        raise GraphError(f"--frames {args.frames}", None, str(error)) from None


def _execute(graph: Graph, args: argparse.Namespace) -> RunResult:
    frames = _frame_selection(args)
    result = run(
        graph,
        cache=None if args.no_cache else args.cache,
        frames=frames,
        backend=args.backend,
        jobs=args.jobs,
        scheduler=args.scheduler,
        progress=False if args.quiet else None,
        adaptive=args.adaptive,
    )
    if not args.quiet or args.explain:
        print(format_summary(result, explain=args.explain), file=sys.stderr)
    if args.summary_json:
        path = Path(args.summary_json)
        path.parent.mkdir(parents=True, exist_ok=True)
        path.write_text(json.dumps(result.summary_json(), indent=1) + "\n")
    for name, value in result.outputs.items():
        print(f"{name}: {_describe_value(value)}")
    return result


def _scalar(text: str) -> Any:
    import yaml

    try:
        return yaml.safe_load(text)
    except yaml.YAMLError:
        return text


def _written(result: RunResult) -> list[str]:
    return sorted({f for files in written_files(result).values() for f in files})


def _describe_value(value: Any) -> str:
    if isinstance(value, Frames):
        return repr(value)
    if isinstance(value, (dict, list, str, int, float, bool)) or value is None:
        try:
            return json.dumps(value, default=_json_fallback)
        except (TypeError, ValueError):
            pass
    shape = getattr(value, "shape", None)
    if shape is not None:
        return f"{type(value).__name__} {getattr(value, 'dtype', '')} {tuple(shape)}"
    text = repr(value)
    return text if len(text) < 200 else text[:197] + "..."


def _json_fallback(value: Any) -> Any:
    if hasattr(value, "tolist"):
        return value.tolist()
    return str(value)


def _cmd_validate(args: argparse.Namespace) -> int:
    graph = load_graph(args.graph, args.set)
    per_frame = sum(n.spec.per_frame for n in graph.nodes.values())
    print(f"{graph.path}: ok ({len(graph.nodes)} nodes, {per_frame} per-frame)")
    return 0


def _cmd_nodes(args: argparse.Namespace) -> int:
    specs = plugins.registry()
    for module, error in plugins.broken().items():
        print(f"warning: could not import {module}: {error}", file=sys.stderr)
    if args.name:
        selected = {
            n: s for n, s in specs.items() if n == args.name or n.startswith(args.name + ".")
        }
        if not selected:
            try:
                plugins.get(args.name)
            except node_api.UnknownNodeError as error:
                raise UsageError(str(error)) from None
        specs = selected
    blocks = [describe_node(spec) for spec in specs.values()]
    print("\n\n".join(blocks) if blocks else "no nodes registered")
    return 0


def describe_node(spec: node_api.NodeSpec) -> str:
    """A node's documentation: kind, doc line, ports with types, parameters with defaults."""
    kind = "per-frame" if spec.per_frame else "whole"
    if spec.sink:
        kind += ", sink"
    if spec.setup is not None:
        kind += ", setup"
    lines = [f"{spec.name}  (v{spec.version}, {kind})"]
    if spec.doc:
        lines.append(f"  {spec.doc}")
    lines.append("  inputs:")
    for port in spec.inputs.values():
        mark = "  (one frame per call)" if port.mapped else ""
        if port.name in spec.setup_inputs:
            mark = "  (setup: once per process)"
        if port.optional:
            mark += "  (optional)"
        lines.append(f"    {port.name}: {port.type_name}{mark}")
    if not spec.inputs:
        lines.append("    none")
    lines.append("  outputs:")
    for port in spec.outputs.values():
        lines.append(f"    {port.name}: {port.type_name}")
    lines.append("  params:")
    for param in spec.params.values():
        default = "required" if param.required else f"default {param.default!r}"
        lines.append(f"    {param.name}: {describe(param.type)} = {default}  -- {param.doc}")
    if not spec.params:
        lines.append("    none")
    return "\n".join(lines)


def _cmd_show(args: argparse.Namespace) -> int:
    graph = load_graph(args.graph, args.set)
    print(format_graph(graph))
    if args.png:
        draw_graph(graph, Path(args.png))
        print(f"wrote {args.png}")
    return 0


def format_graph(graph: Graph) -> str:
    """The DAG as text: nodes in run order with variant, kind, parameters and inputs."""
    lines = [f"graph {graph.path}"]
    if graph.description:
        lines.append(f"  {graph.description}")
    if len(graph.files) > 1:
        lines.append("  from " + " <- ".join(p.name for p in reversed(graph.files)))
    if graph.frames is not None:
        lines.append(f"  frames {repr(Frames(dict.fromkeys(graph.frames)))[7:-1]}")
    for name, graph_node in graph.nodes.items():
        spec = graph_node.spec
        kind = "per-frame" if spec.per_frame else "whole"
        lines.append(f"{name}  [{spec.name}, {kind}{', sink' if spec.sink else ''}]")
        changed = {k: v for k, v in graph_node.params.items() if spec.params[k].default != v}
        for key, value in changed.items():
            lines.append(f"    {key} = {value!r}")
        for port, wire in graph_node.inputs.items():
            lines.append(f"    {port} <- {wire}  ({spec.inputs[port].type_name})")
    for name, wire in graph.outputs.items():
        lines.append(f"output {name} = {wire}")
    return "\n".join(lines)


def _cmd_cache(args: argparse.Namespace) -> int:
    cache = Cache(args.cache)
    if args.action == "info":
        info = cache.info()
        if args.json:
            print(json.dumps(info, indent=1))
            return 0
        print(
            f"cache {info['folder']}: {info['entries']} entries, {_size(info['bytes'])}, "
            f"{info['runs']} runs recorded"
        )
        for name, record in info["nodes"].items():
            print(f"  {name:32s} {record['entries']:7d} entries  {_size(record['bytes']):>10s}")
        return 0
    if args.action == "clear":
        count = cache.clear()
        print(f"cleared {count} entries from {cache.folder}")
        return 0
    keep = args.keep_runs
    if keep is None and args.older_than is None:
        keep = 10
    if keep is not None and keep < 0:
        raise UsageError("--keep-runs must be >= 0")
    count = cache.prune(older_than_days=args.older_than, keep_runs=keep)
    print(f"pruned {count} entries from {cache.folder}")
    return 0


def _size(count: int) -> str:
    value = float(count)
    for unit in ("B", "kB", "MB", "GB"):
        if value < 1024 or unit == "GB":
            return f"{value:.0f} {unit}" if unit == "B" else f"{value:.1f} {unit}"
        value /= 1024
    return f"{value:.1f} GB"


if __name__ == "__main__":
    main()
