"""The ``ebdt`` command line.

Exit status: 0 success; 1 a node failed (``FrameError`` / ``NodeError``: node, frame and
input files are named; set ``EBDT_DEBUG=1`` for the traceback); 2 a graph error
(``FILE:LINE: message``) or bad command-line usage; 130 interrupted (finished results stay
cached).
"""

from __future__ import annotations

import argparse
import contextlib
import json
import os
import sys
from collections.abc import Sequence
from pathlib import Path
from typing import TYPE_CHECKING, Any

from ebdt.runner import extensions
from ebdt.runner.backends import BACKENDS, DEFAULT_BACKEND
from ebdt.runner.errors import GraphError, RunError
from ebdt.runner.types import Frames

if TYPE_CHECKING:  # the rest is imported where it is used: `ebdt --help` stays quick
    from ebdt.runner import node as node_api
    from ebdt.runner.cache import Cache
    from ebdt.runner.graph import Graph
    from ebdt.runner.results import RunResult

DEFAULT_CACHE = ".ebdt-cache"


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
            from ebdt.runner.summary import format_summary

            print(
                format_summary(error.summary, explain=getattr(args, "explain", False)),
                file=sys.stderr,
            )
        print(f"error: {error}", file=sys.stderr)
        if os.environ.get("EBDT_DEBUG") and error.details:
            print(error.details, file=sys.stderr)
        status = 1
    except BrokenPipeError:  # `ebdt cache info --json | head`: the reader has gone
        _silence_stdout()
        status = 0
    except OSError as error:  # the cache or output folder cannot be written, a file is gone
        print(f"error: {error}", file=sys.stderr)
        status = 1
    except KeyboardInterrupt:
        print("interrupted: finished results are cached; run again to resume", file=sys.stderr)
        status = 130
    try:
        sys.stdout.flush()
    except BrokenPipeError:
        _silence_stdout()
    raise SystemExit(status or 0)


def _silence_stdout() -> None:
    """Point stdout at /dev/null so that the interpreter's last flush cannot fail."""
    devnull = os.open(os.devnull, os.O_WRONLY)
    with contextlib.suppress(OSError, ValueError):
        os.dup2(devnull, sys.stdout.fileno())


# --------------------------------------------------------------------------------------
# Arguments


def _parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog="ebdt",
        description="Memoizing node graphs: run, inspect, sweep and cache them.",
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    examples = [
        ("ebdt nodes", "every registered node: ports, parameters, docs"),
        ("ebdt cache info", "what the cache holds, by node"),
    ]
    commands = parser.add_subparsers(dest="command", metavar="COMMAND")

    p = commands.add_parser("run", help="run a graph (YAML file or packaged graph name)")
    p.add_argument("graph", help="YAML file, or a packaged graph name (demo, dt, ebdt, ...)")
    graph_options(p)
    run_options(p)
    p.set_defaults(handler=_cmd_run)

    p = commands.add_parser(
        "sweep", help="run a graph over a grid of settings; a table and a comparison page"
    )
    p.add_argument("graph", help="YAML file, or a packaged graph name")
    p.add_argument(
        "--grid",
        action="append",
        required=True,
        metavar="KEY=V1,V2",
        help="a swept setting, KEY as in --set (NODE.node=A,B or NODE.params.P=1,2); "
        "repeat for the Cartesian product",
    )
    graph_options(p)
    run_options(p, out_required=True, with_report=False)
    p.set_defaults(handler=_cmd_sweep)

    p = commands.add_parser("validate", help="check a graph without running it")
    p.add_argument("graph")
    graph_options(p)
    p.set_defaults(handler=_cmd_validate)

    p = commands.add_parser("nodes", help="list the registered nodes (ports, parameters)")
    p.add_argument("name", nargs="?", help="a node name, or a stage prefix like 'blend'")
    p.set_defaults(handler=_cmd_nodes)

    p = commands.add_parser("show", help="print a graph's nodes, variants and wiring")
    p.add_argument("graph")
    graph_options(p)
    p.add_argument("--png", metavar="PATH", help="also draw the DAG into a PNG file")
    p.set_defaults(handler=_cmd_show)

    p = commands.add_parser("cache", help="inspect, verify or clean the cache folder")
    p.add_argument("action", choices=("info", "clear", "prune", "verify"))
    p.add_argument("folder", nargs="?", metavar="DIR", help="cache folder (or --cache DIR)")
    p.add_argument("--cache", metavar="DIR", help=f"cache folder (default {DEFAULT_CACHE})")
    p.add_argument(
        "--sample",
        type=_positive,
        metavar="N",
        help="verify: N entries at random (and, with --graph, N of its frames)",
    )
    p.add_argument(
        "--graph",
        metavar="GRAPH",
        help="verify: also run GRAPH into a fresh folder and compare its results",
    )
    graph_options(p)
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

    for register in extensions.commands():
        examples += register(commands) or []
    parser.epilog = _epilog(examples)
    return parser


def _epilog(examples: Sequence[tuple[str, str]]) -> str:
    lines = [f"  {command}\n      {what}" if what else f"  {command}" for command, what in examples]
    return (
        "examples:\n" + "\n".join(lines) + "\n\nexit status: 0 ok, 1 a node failed, "
        "2 a graph or usage error, 130 interrupted"
    )


def graph_options(p: argparse.ArgumentParser) -> None:
    """The ``--set KEY=VALUE`` option of every command that loads a graph."""
    p.add_argument(
        "--set",
        action="append",
        default=[],
        metavar="KEY=VALUE",
        help="override: NODE.node=NAME, NODE.params.P=VALUE, NODE.inputs.PORT=SRC, "
        "frames=SEL, outputs.NAME=NODE[.PORT] (printed after the run)",
    )


def run_options(
    p: argparse.ArgumentParser,
    *,
    out_default: str = ".",
    out_required: bool = False,
    report_default: str = "",
    with_report: bool = True,
) -> None:
    """The options of every command that runs a graph (frames, jobs, cache, out, ...)."""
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
        default=DEFAULT_BACKEND,
        help=f"where per-frame nodes run (default {DEFAULT_BACKEND}; fork: --jobs processes "
        "forked once a node's setup is built, sharing it; threading: --jobs threads; loky: "
        "worker processes started afresh)",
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
        "--overwrite",
        action="store_true",
        help="replace files in the output folder that ebdt did not write (else the run "
        "stops before writing anything and names them)",
    )
    if with_report:
        p.add_argument(
            "--report",
            metavar="DIR",
            default=None,
            help="write a self-contained HTML report of the run to DIR/index.html"
            + (f" (default {report_default})" if report_default else ""),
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


def _cmd_sweep(args: argparse.Namespace) -> int:
    from ebdt.runner import sweep
    from ebdt.runner.sweep_report import write_sweep_report

    out = Path(args.out)
    points = sweep.sweep(
        args.graph,
        args.grid,
        out,
        overrides=args.set,
        cache=None if args.no_cache else args.cache,
        backend=args.backend,
        jobs=args.jobs,
        scheduler=args.scheduler,
        frames=frame_selection(args),
        overwrite=args.overwrite,
    )
    axes = [sweep.parse_axis(text) for text in args.grid]
    index = write_sweep_report(out / "report", axes, points)
    if not args.quiet:
        names = sweep.columns(axes, points)
        for row in sweep.rows(axes, points):
            cells = [
                f"{k}={row[k]:.4g}" if isinstance(row[k], float) else f"{k}={row[k]}"
                for k in names
                if k in row
            ]
            print("  " + "  ".join(cells), file=sys.stderr)
    print(f"{len(points)} points: {out.resolve() / 'sweep.csv'}")
    print(f"report: {index.resolve()}")
    failed = [point for point in points if point.error]
    for point in failed:
        print(f"point {point.number} failed: {point.error}", file=sys.stderr)
    if failed:
        print(f"{len(failed)} of {len(points)} points failed", file=sys.stderr)
    return 1 if failed else 0


def _cmd_run(args: argparse.Namespace) -> int:
    from ebdt.runner.graph import load_graph

    graph = load_graph(args.graph, args.set, out=args.out)
    result = execute(graph, args)
    files = written(result)
    if files and not args.quiet:
        print("files:", file=sys.stderr)
        for line in file_listing(files):
            print(f"  {line}", file=sys.stderr)
    report(result, args.report, quiet=args.quiet)
    return 0


def report(result: RunResult, folder: str | None, *, quiet: bool, title: str = "") -> None:
    """Write the run's HTML report into ``folder`` (nothing when it is None)."""
    from ebdt.runner.report import write_report

    if folder is None:
        return
    index = write_report(result, folder, title=title or None)
    if not quiet:
        print(f"report: {index}", file=sys.stderr)


def file_listing(files: Sequence[str]) -> list[str]:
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


def frame_selection(args: argparse.Namespace) -> Sequence[int] | None:
    """The ``--frames`` selection (a ``FrameSelection``: a range, however long), or None."""
    from ebdt.runner.graph import parse_frames

    if not getattr(args, "frames", None):
        return None
    try:
        return parse_frames(args.frames)
    except ValueError as error:
        raise GraphError(f"--frames {args.frames}", None, str(error)) from None


def execute(graph: Graph, args: argparse.Namespace, *, report: str | None = None) -> RunResult:
    """Run ``graph`` as the command's options say; print its summary and outputs.

    ``report`` (default ``--report``) and ``--summary-json`` pass the write gate with the
    graph's own outputs before any work (``write_gate.WriteRefusedError``, exit status 2).
    """
    from ebdt.runner import write_gate
    from ebdt.runner.results import all_notes
    from ebdt.runner.scheduler import run
    from ebdt.runner.summary import format_summary

    report = report if report is not None else getattr(args, "report", None)
    targets = []
    if report:
        folder = write_gate.Target(Path(report), "--report", folder=True)
        targets += [folder, write_gate.Target(Path(report) / "index.html", "--report")]
    if getattr(args, "summary_json", None):
        targets.append(write_gate.Target(Path(args.summary_json), "--summary-json"))
    write_gate.check(targets, write_gate.graph_inputs(graph.nodes.values()))
    frames = frame_selection(args)
    result = run(
        graph,
        cache=None if args.no_cache else args.cache,
        frames=frames,
        backend=args.backend,
        jobs=args.jobs,
        scheduler=args.scheduler,
        progress=False if args.quiet else None,
        adaptive=args.adaptive,
        overwrite=args.overwrite,
    )
    if not args.quiet or args.explain:
        print(format_summary(result, explain=args.explain), file=sys.stderr)
    else:  # what a node told the user is said even when quiet
        for text in all_notes(result.summary):
            print(f"note: {text}", file=sys.stderr)
    if args.summary_json:
        with write_gate.atomic(Path(args.summary_json)) as handle:
            handle.write((json.dumps(result.summary_json(), indent=1) + "\n").encode())
    for name, value in result.outputs.items():
        print(f"{name}: {_describe_value(value)}")
    return result


def written(result: RunResult) -> list[str]:
    from ebdt.runner.report import written_files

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
    from ebdt.runner.graph import load_graph

    graph = load_graph(args.graph, args.set, missing_ok=True)
    per_frame = sum(n.spec.per_frame for n in graph.nodes.values())
    if graph.missing:
        for where, message in graph.missing:
            print(f"{where}: {message}", file=sys.stderr)
        print(
            f"{graph.path}: valid, but {len(graph.missing)} required parameter(s) are not set "
            "(the graph's inputs): set them with --set",
            file=sys.stderr,
        )
        return 2
    print(f"{graph.path}: ok ({len(graph.nodes)} nodes, {per_frame} per-frame)")
    return 0


def _cmd_nodes(args: argparse.Namespace) -> int:
    from ebdt.runner import node as node_api
    from ebdt.runner import plugins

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
    from ebdt.runner.graph import describe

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
    from ebdt.runner.graph import load_graph
    from ebdt.runner.report import draw_graph

    graph = load_graph(args.graph, args.set, missing_ok=True)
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
        lines.append(f"  frames {graph.frames}")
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
    if graph.missing:
        lines.append("missing inputs (set them with --set before running):")
        lines += [f"  {message}" for _, message in graph.missing]
    return "\n".join(lines)


def _cmd_cache(args: argparse.Namespace) -> int:
    from ebdt.runner.cache import Cache
    from ebdt.runner.store import MARKER

    if args.folder and args.cache and Path(args.folder).resolve() != Path(args.cache).resolve():
        raise UsageError(f"two cache folders given: {args.folder} and --cache {args.cache}")
    cache = Cache(args.folder or args.cache or DEFAULT_CACHE)
    if args.older_than is not None and not args.older_than >= 0:  # NaN fails this too
        raise UsageError(f"--older-than must be a number of days >= 0, got {args.older_than}")
    if args.keep_runs is not None and args.keep_runs < 0:
        raise UsageError(f"--keep-runs must be >= 0, got {args.keep_runs}")
    if (args.graph or args.set) and args.action != "verify":
        raise UsageError(f"--graph and --set are options of verify, not of {args.action}")
    if not cache.is_cache():
        raise UsageError(
            f"{cache.folder} is not an ebdt cache (no {MARKER} in it); nothing was touched"
        )
    if args.action == "info":
        return _cache_info(cache, args.json)
    if args.action == "verify":
        return _cache_verify(cache, args)
    if args.action == "clear":
        count = cache.clear()
        print(f"cleared {count} entries from {cache.folder}")
        return 0
    keep = args.keep_runs
    if keep is None and args.older_than is None:
        keep = 10
    count = cache.prune(older_than_days=args.older_than, keep_runs=keep)
    print(f"pruned {count} entries from {cache.folder}")
    return 0


def _cache_info(cache: Cache, as_json: bool) -> int:
    info = cache.info()
    if as_json:
        print(json.dumps(info, indent=1))
        return 0
    print(
        f"cache {info['folder']}: {info['entries']} entries, {_size(info['bytes'])}, "
        f"{info['runs']} runs recorded"
    )
    for name, record in info["nodes"].items():
        print(f"  {name:32s} {record['entries']:7d} entries  {_size(record['bytes']):>10s}")
    return 0


def _cache_verify(cache: Cache, args: argparse.Namespace) -> int:
    """``ebdt cache verify``: exit 0 if nothing differs, 1 (each finding printed) if not."""
    from ebdt.runner import plugins, verify

    plugins.registry()  # the nodes' codecs, to decode their values
    checked, findings = verify.verify_entries(cache, args.sample)
    print(f"{checked} entries checked in {cache.folder}: {len(findings)} not as written")
    if args.graph:
        from ebdt.runner.graph import load_graph

        graph = load_graph(args.graph, args.set)
        compared, differing = verify.verify_results(cache, graph, args.sample)
        print(f"{compared} results of {args.graph} recomputed: {len(differing)} differ")
        findings += differing
    for finding in findings:
        print(f"  {finding}")
    return 1 if findings else 0


def _size(count: int) -> str:
    value = float(count)
    for unit in ("B", "kB", "MB", "GB"):
        if value < 1024 or unit == "GB":
            return f"{value:.0f} {unit}" if unit == "B" else f"{value:.1f} {unit}"
        value /= 1024
    return f"{value:.1f} GB"


if __name__ == "__main__":
    main()
