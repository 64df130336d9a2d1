"""The mesh app's commands: ``ebdt transfer`` (a packaged graph, its paths set from
options, every file checked before work) and ``ebdt demo`` (the synthetic creature).

Registered with the runner's command line through the ``ebdt.commands`` entry point.
"""

from __future__ import annotations

import argparse
import re
import tempfile
from collections.abc import Iterable, Mapping, Sequence
from pathlib import Path
from typing import TYPE_CHECKING, Any

from ebdt.app import suggest
from ebdt.runner import cli
from ebdt.runner.types import Frames

if TYPE_CHECKING:  # the graph machinery is imported on use: `ebdt --help` stays quick
    from ebdt.runner.graph import Graph

# How `ebdt transfer` options become `--set` overrides of the packaged graph
# `<method>.yaml`. `{}` is replaced by the option's value as YAML that the graph reads
# back exactly (`yaml12.format_value`: floats by repr, strings double-quoted).
# `--example N=PATH` (repeatable) becomes one mapping {N: PATH, ...} for io.load_frames'
# `files` parameter, so the files may have any names. A USD `--source` without
# `--source-ref` is its own reference (load_source_ref reads the stage's rest points), and
# `--source-prim` picks the mesh of both when they are USD stages.
TRANSFER_OVERRIDES: dict[str, list[str]] = {
    "source_ref": ["load_source_ref.params.path={}"],
    "source_ref_prim": ["load_source_ref.params.prim={}"],
    "source": ["load_source.params.pattern={}"],
    "source_prim": ["load_source.params.prim={}"],
    "target": ["load_target.params.path={}"],
    "target_prim": ["load_target.params.prim={}"],
    "examples": ["load_examples.params.pattern={}"],
    "example": ["load_examples.params.files={}"],
    "markers": ["correspondence.node=correspondence.markers", "correspondence.params.markers={}"],
    "pin": ["contacts.params.pin_file={}"],
    "out": ["write.params.folder={}"],
    "format": ["write.params.format={}"],
    "fps": ["write.params.fps={}"],
    "precision": ["write.params.precision={}"],
    "up_axis": [f"{n}.params.up_axis={{}}" for n in ("load_source_ref", "load_source", "write")]
    + ["load_target.params.up_axis={}"],
    "examples_up_axis": ["load_examples.params.up_axis={}"],
    "meters_per_unit": [
        f"{n}.params.meters_per_unit={{}}"
        for n in ("load_source_ref", "load_source", "load_target")
    ],
    "examples_meters_per_unit": ["load_examples.params.meters_per_unit={}"],
}
TRANSFER_METHODS = ("dt", "ebdt", "pyun")
MIN_EXAMPLES = 2
"""Fewest target examples the example-based methods accept (ebdt, pyun)."""


def register(commands: Any) -> list[tuple[str, str]]:
    """Add ``demo`` and ``transfer`` to the ``ebdt`` subcommands; returns help examples."""
    p = commands.add_parser("demo", help="run the built-in demo (synthetic creature)")
    cli.graph_options(p)
    cli.run_options(p, out_default="ebdt-demo", report_default="OUT/report")
    p.set_defaults(handler=_cmd_demo)

    p = commands.add_parser("transfer", help="transfer a source animation onto a target")
    p.add_argument(
        "--source-ref",
        metavar="S0",
        help="source reference mesh (default, for a USD --source: the stage's rest points)",
    )
    p.add_argument(
        "--source",
        required=True,
        metavar="GLOB|STAGE",
        help="source frames, e.g. 'd/*.obj', a .pc2/.npz, or a USD stage (.usd/.usda/.usdc: "
        "the time samples of a mesh's points, frame = time code)",
    )
    p.add_argument("--target", required=True, metavar="T0", help="target reference mesh (or USD)")
    p.add_argument(
        "--source-prim",
        metavar="PATH",
        help="the mesh prim of a USD --source (and USD --source-ref), e.g. /World/Cat; "
        "needed when the stage holds several meshes",
    )
    p.add_argument(
        "--target-prim", metavar="PATH", help="the mesh prim of a USD --target, e.g. /World/Lion"
    )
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
    p.add_argument(
        "--pin",
        metavar="FILE",
        help="pin file: target vertices that stay still, one 'VERTEX [FIRST:LAST]' a line",
    )
    p.add_argument(
        "--format",
        choices=("obj", "npz", "ply", "pc2", "glb", "usd"),
        default=None,
        help="output: obj (default), ply, npz, pc2, glb, or usd (OUT/animation.usd: the "
        "target's polygons and UVs, points time-sampled per frame)",
    )
    p.add_argument(
        "--fps",
        type=float,
        default=None,
        help="frames per second of a glb or usd (default: a USD target's, else 24)",
    )
    p.add_argument(
        "--up-axis",
        choices=("y", "z"),
        default=None,
        help="up axis of the OBJ/PLY/PC2 inputs and outputs (default y; USD says its own)",
    )
    p.add_argument(
        "--meters-per-unit",
        type=float,
        default=None,
        metavar="M",
        help="metres per unit of the OBJ/PLY/PC2 inputs (default 1; USD says its own)",
    )
    p.add_argument(
        "--precision",
        choices=("float64", "float32"),
        default=None,
        help="obj coordinates: float64 (default, read back exactly) or float32 (the shortest "
        "text of their float32, as DCCs store them: smaller files)",
    )
    cli.graph_options(p)
    cli.run_options(p, out_required=True)
    p.set_defaults(handler=_cmd_transfer)
    suggest.add_command(commands)  # ebdt suggest-examples (app/suggest.py)
    return [
        ("ebdt demo", "the built-in synthetic creature, with a report"),
        ("ebdt run demo --set blend.node=blend.linear --explain", "swap a variant, say why"),
        (
            "ebdt sweep demo --grid weights.params.beta=0,2 --out sweep",
            "a comparison table of two settings",
        ),
        ("ebdt show ebdt", "the paper's graph: nodes, variants, wiring, missing inputs"),
        ("ebdt nodes blend", "what the blend variants take"),
        (
            "ebdt transfer --source-ref source/rest.obj --source 'source/frame_*.obj' "
            "--target target/rest.obj --out out",
            "plain deformation transfer of your own meshes",
        ),
    ]


def load_graph(name: str, overrides: Iterable[str], out: str | None = None) -> Graph:
    """``ebdt.runner.graph.load_graph`` of a packaged graph, imported on first use."""
    from ebdt.runner.graph import load_graph as load

    return load(name, overrides, out=out)


def _cmd_demo(args: argparse.Namespace) -> int:
    """``ebdt demo``: the packaged demo graph, then its report and the files it wrote."""
    graph = load_graph("demo", args.set, out=args.out)
    report = args.report or str(Path(args.out) / "report")
    result = cli.execute(graph, args, report=report)
    cli.report(result, report, quiet=True, title="ebdt demo: the synthetic creature")
    print(f"demo results in {Path(args.out).resolve()}:")
    for line in cli.file_listing(cli.written(result)):
        print(f"  {line}")
    print(f"  report: {Path(report).resolve() / 'index.html'}")
    return 0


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
        raise cli.UsageError("give --examples GLOB or --example N=PATH, not both")
    if method == "dt" and given:
        raise cli.UsageError(
            "--method dt uses no examples and would ignore them; "
            "choose --method ebdt or pyun, or drop --examples/--example"
        )
    if method != "dt" and not given:
        raise cli.UsageError(
            f"--method {method} needs at least {MIN_EXAMPLES} target examples "
            "(--examples GLOB or --example N=PATH, repeated)"
        )
    source_ref, source_ref_prim = _source_reference(args)
    values: dict[str, Any] = {
        "source_ref": source_ref,
        "source_ref_prim": source_ref_prim,
        "source": args.source,
        "source_prim": args.source_prim,
        "target": args.target,
        "target_prim": args.target_prim,
        "examples": args.examples,
        "markers": args.markers,
        "pin": args.pin,
        "out": args.out,
        "format": args.format,
        "fps": args.fps,
        "precision": args.precision,
        "up_axis": args.up_axis,
        "meters_per_unit": args.meters_per_unit,
        "examples_up_axis": args.up_axis if method != "dt" else None,
        "examples_meters_per_unit": args.meters_per_unit if method != "dt" else None,
    }
    for option in ("source_ref", "source", "target", "examples", "markers", "pin", "out"):
        if values[option] is not None:
            values[option] = str(Path(values[option]).expanduser().absolute())
    if values["examples"] is not None and Path(values["examples"]).is_dir():
        values["examples"] = _mesh_files(Path(values["examples"]))
    examples: dict[int, str] = {}
    if args.example:
        for item in args.example:
            number, sep, path = item.partition("=")
            if not sep or not re.fullmatch(r"\s*-?\d+\s*", number) or not path:
                raise cli.UsageError(f"--example expects N=PATH, got {item!r}")
            if int(number) in examples:
                raise cli.UsageError(
                    f"--example {item}: frame {int(number)} already has {examples[int(number)]}"
                )
            examples[int(number)] = str(Path(path).expanduser().absolute())
        values["example"] = examples
    _check_transfer(values, examples, method, cli.frame_selection(args))
    _check_markers(values)
    _check_pins(values)
    overrides = transfer_overrides(values)
    with tempfile.TemporaryDirectory(prefix="ebdt-markers-") as folder:
        overrides += _scene_markers(values, Path(folder))
        overrides += _scene_pins(values)
        graph = load_graph(method, [*overrides, *args.set], out=args.out)
        result = cli.execute(graph, args)
    cli.report(result, args.report, quiet=args.quiet, title=f"ebdt transfer --method {method}")
    print(f"{method}: results in {Path(args.out).resolve()}:")
    for line in cli.file_listing(cli.written(result)):
        print(f"  {line}")
    return 0


def transfer_overrides(values: Mapping[str, Any]) -> list[str]:
    """``--set`` strings of the options given (``TRANSFER_OVERRIDES``; None: not given),
    each value written as YAML the graph reads back exactly (``--fps 1e-5`` stays 1e-5,
    ``--example`` a mapping with integer keys)."""
    from ebdt.runner.yaml12 import format_value

    overrides = []
    for option, templates in TRANSFER_OVERRIDES.items():
        value = values.get(option)
        if value is None:
            continue
        text = format_value(value)
        overrides += [t.replace("{}", text) for t in templates]
    return overrides


def _scene_markers(values: Mapping[str, Any], folder: Path) -> list[str]:
    """The overrides of ``--markers`` for the ``ebdt_marker_<name>`` vertex groups of a
    USD source reference and target (``usd_scene.usd_marker_pairs``, written as a marker
    file in ``folder``) when no ``--markers`` is given; none when they share no marker."""
    if values["markers"] is not None or not (
        _is_usd(values["source_ref"]) and _is_usd(values["target"])
    ):
        return []
    from ebdt.nodes.correspondence.marker_files import write_markers
    from ebdt.nodes.io.usd_scene import read_usd_vertex_groups, usd_marker_pairs

    try:
        source = read_usd_vertex_groups(values["source_ref"], values["source_ref_prim"])
        target = read_usd_vertex_groups(values["target"], values["target_prim"])
    except (OSError, ValueError) as error:
        raise cli.UsageError(f"markers from the USD vertex groups: {error}") from None
    pairs, names = usd_marker_pairs(source, target)
    if not len(pairs):
        return []
    written = write_markers(folder / "markers.txt", pairs, names, origin="ebdt_marker_ groups")
    from ebdt.runner.yaml12 import format_value

    path = format_value(str(written))
    return [t.replace("{}", path) for t in TRANSFER_OVERRIDES["markers"]]


def _scene_pins(values: Mapping[str, Any]) -> list[str]:
    """The override of the contacts stage's ``pins`` for the ``ebdt_pin`` vertex group of a
    USD target (``usd_scene.usd_pins``: its vertices of weight > 0.5, pinned for the whole
    shot) when no ``--pin`` is given; none when the target has no such group."""
    if values["pin"] is not None or not _is_usd(values["target"]):
        return []
    from ebdt.nodes.io.usd_scene import read_usd_vertex_groups, usd_pins
    from ebdt.runner.yaml12 import format_value

    try:
        pins = usd_pins(read_usd_vertex_groups(values["target"], values["target_prim"]))
    except (OSError, ValueError) as error:
        raise cli.UsageError(f"pins from the USD vertex group ebdt_pin: {error}") from None
    if not len(pins):
        return []
    return [f"contacts.params.pins={format_value([str(v) for v in pins.tolist()])}"]


def _is_usd(path: str | None) -> bool:
    from ebdt.nodes.io.usd import USD_SUFFIXES  # pxr itself is imported on use

    return path is not None and Path(path).suffix.lower() in USD_SUFFIXES


def _source_reference(args: argparse.Namespace) -> tuple[str, str | None]:
    """(``--source-ref``, its prim): a USD ``--source`` is its own reference when
    ``--source-ref`` is left out; ``--source-prim`` / ``--target-prim`` only for USD files."""
    if args.source_prim is not None and not (_is_usd(args.source) or _is_usd(args.source_ref)):
        raise cli.UsageError("--source-prim picks a mesh of a USD stage; --source is no stage")
    if args.target_prim is not None and not _is_usd(args.target):
        raise cli.UsageError(f"--target-prim picks a mesh of a USD stage; {args.target} is none")
    if args.source_ref is None and not _is_usd(args.source):
        raise cli.UsageError(
            "--source-ref S0 is required (it may be left out only when --source is a USD "
            "stage, whose rest points are the reference)"
        )
    source_ref = args.source_ref if args.source_ref is not None else args.source
    return source_ref, args.source_prim if _is_usd(source_ref) else None


def _mesh_files(folder: Path) -> list[str]:
    """The frame files (OBJ / PLY / OFF) directly in ``folder``, sorted."""
    from ebdt.nodes.io import FRAME_SUFFIXES

    files = sorted(str(p) for p in folder.iterdir() if p.suffix.lower() in FRAME_SUFFIXES)
    if not files:
        raise cli.UsageError(f"--examples {folder}: no {'/'.join(FRAME_SUFFIXES)} files in it")
    return files


def _check_transfer(
    values: Mapping[str, Any],
    examples: Mapping[int, str],
    method: str,
    selection: Sequence[int] | None,
) -> None:
    """Check ``ebdt transfer``'s files before running; ``cli.UsageError`` names file and frame.

    Reads the source frames' numbers (not their vertices), the target's vertex count and
    each example's vertices; a USD source or target is opened and its mesh prim found
    (a USD source that is its own reference must have rest points, not only samples).
    """
    from ebdt.nodes import io

    try:
        source = io.read_frames(values["source"], lazy=True, prim=values["source_prim"]).numbers
    except (OSError, ValueError) as error:  # missing files, unnumbered names, bad formats
        raise cli.UsageError(
            f"--source {values['source']}: {_usd_hint(error, '--source-prim')}"
        ) from None
    if values["source_ref"] == values["source"]:  # a USD source as its own reference
        try:
            io.read_usd_mesh(values["source"], values["source_prim"], rest_only=True)
        except (OSError, ValueError) as error:
            rest = isinstance(error, io.UsdTimeError)  # only time samples: no rest pose
            hint = "; give the source's rest pose with --source-ref S0" if rest else ""
            raise cli.UsageError(f"--source {values['source']}: {error}{hint}") from None
    target_count = None  # vertices of a USD target, read once
    if _is_usd(values["target"]):  # the prim is found (or refused) before any work
        try:
            target = io.read_usd_mesh(values["target"], values["target_prim"])
            target_count = len(target.vertices)
        except (OSError, ValueError) as error:
            raise cli.UsageError(
                f"--target {values['target']}: {_usd_hint(error, '--target-prim')}"
            ) from None
    if values["examples"] is not None:
        try:
            numbered = io.frame_numbers(io.expand_paths(values["examples"]))
        except (OSError, ValueError) as error:
            given = values["examples"]
            label = given if isinstance(given, str) else str(Path(given[0]).parent)
            raise cli.UsageError(
                f"--examples {label}: {error}; or number them explicitly with --example N=PATH"
            ) from None
        examples = {n: str(p) for n, p in numbered.items()}
    for number, path in examples.items():
        if not Path(path).is_file():
            raise cli.UsageError(f"example {path} (frame {number}): file not found")
    if method == "dt":
        return
    if len(examples) < MIN_EXAMPLES:
        listed = ", ".join(f"{p} (frame {n})" for n, p in examples.items())
        raise cli.UsageError(
            f"--method {method} needs at least {MIN_EXAMPLES} target examples, got "
            f"{len(examples)}: {listed}"
        )
    span = _span(source)
    for number, path in examples.items():
        if number not in source:
            raise cli.UsageError(
                f"example {path} is for frame {number}, but the source has no frame {number} "
                f"(source frames: {span})"
            )
        if selection is not None and number not in selection:
            raise cli.UsageError(
                f"example {path} is for frame {number}, which --frames does not select "
                f"(selected: {selection}); key frames must be transferred"
            )
    try:  # an OBJ's v lines alone (the fast parser), not its faces
        count = target_count or len(io.read_vertices(values["target"]))
    except (OSError, ValueError) as error:
        raise cli.UsageError(f"target {values['target']}: {error}") from None
    for number, path in examples.items():
        try:
            example = len(io.read_vertices(path))
        except (OSError, ValueError) as error:
            raise cli.UsageError(f"example {path} (frame {number}): {error}") from None
        if example != count:
            raise cli.UsageError(
                f"example {path} (frame {number}) has {example} vertices, but the target "
                f"{values['target']} has {count}"
            )


def _check_markers(values: Mapping[str, Any]) -> None:
    """``--markers FILE``, read before any work: ``cli.UsageError`` naming the file and line
    of a malformed marker file, or a file far too big for one (refused before the run
    digests its bytes for the cache keys)."""
    if values.get("markers") is None:
        return
    from ebdt.nodes.correspondence.marker_files import read_markers
    from ebdt.runner.errors import InputError

    try:
        read_markers(values["markers"])
    except (InputError, OSError) as error:
        raise cli.UsageError(f"--markers {error}") from None


def _check_pins(values: Mapping[str, Any]) -> None:
    """``--pin FILE``, read before any work: ``cli.UsageError`` naming the file and line of
    a malformed pin or of a vertex the target does not have."""
    if values["pin"] is None:
        return
    from ebdt.nodes import io
    from ebdt.nodes.contacts.pins import PinError, check_pins, read_pins

    try:
        pins = read_pins(values["pin"])
        if _is_usd(values["target"]):
            count = len(io.read_usd_mesh(values["target"], values["target_prim"]).vertices)
        else:
            count = len(io.read_vertices(values["target"]))
        check_pins(pins, count)
    except PinError as error:
        raise cli.UsageError(f"--pin {error}") from None
    except (OSError, ValueError) as error:
        raise cli.UsageError(f"target {values['target']}: {error}") from None


def _usd_hint(error: Exception, option: str) -> str:
    """A reader's message, its generic way of picking a USD prim said as this command's
    ``option`` (``--source-prim``)."""
    from ebdt.nodes.io.usd import PRIM_OPTION

    return str(error).replace(PRIM_OPTION, f"{option} PATH")


def _span(numbers: Sequence[int]) -> str:
    return repr(Frames(dict.fromkeys(numbers)))[7:-1]
