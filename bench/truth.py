"""Benchmark: every method against the synthetic creature's ground truth, as users run it.

For each seed and case, runs ``graphs/demo.yaml`` (the built-in creature, automatic
segmentation and RBF width β) through ``ebdt.runner.run``, with ``--set`` overrides only:
the case's creature parameters, plus one extra blend and reconstruct node per variant,
wired exactly like the graph's own ``blend`` and ``reconstruct`` nodes (every blend
variant outputs gradients: the stage's contract, ``ebdt.nodes.blend``). Methods: plain
deformation transfer (dt), Pyun et al.'s displacement blending (pyun), ``blend.linear``
and ``blend.polar_exp``, each with ``side`` right and left; the graph's own ``blend``
(the default: polar_exp, side right) is marked ``*``.

Per seed it prints a table: mean error on the non-example frames (``evaluate.truth``:
mean vertex distance after removing the best translation, % of the target's bounding-box
diagonal), its ratio to dt, the largest error at the example frames, and milliseconds per
frame of the method's blend and reconstruct nodes; then the segmentation's agreement with
the true parts (adjusted Rand index) and every default stage's time per frame (run
summary: seconds / frames, one-time setup included: the graph's own ``reconstruct`` pays
the factorization that the variants' reconstruct nodes then share in-process).

Cases: ``same`` (the creature's default) and ``opposite`` (the target's forearms twist
the other way, so the key corrections differ by rotations over 45 degrees: the case where
linear matrix blending shrinks; the largest angle between key corrections over faces, and
its 90th percentile, are printed). Then the requirements, checked, and last the
line ``ebdt/dt=R``: the default method's error over dt's, worst over the seeds of the
first case (``same`` unless only ``opposite`` is run).

Then the **broad benchmark** (``measure_broad``): the creature with ``variety: true``, so
that every seed draws its own proportions of source and target, its own characteristic
deformation per limb and character (bulge, crease or twist, random sign, placement and
amount), its own animation ranges and phases, 24-36 frames, and its 3 example frames by
the generator's own logic (the strongest poses, ``synthetic.motion.key_frames``), never
by ours. Per seed it prints ebdt/dt for the graph's default pose features and for the
other built-in variant (``parameterize.patch_rotations``, the paper's, or
``parameterize.relative_rotations``), and for the default with the examples taken as the
truth at the frames ``examples.suggest`` (``ebdt suggest-examples``) names, then the worst
and the mean. Two seed sets:

- ``TUNING_SEEDS`` (0-7): the seeds every choice of ours was tuned on (feature variant,
  ``absolute``, RBF width);
- ``HELD_OUT_SEEDS`` (100-103): never looked at while tuning, reported separately; a
  variant earns the default by its worst case here (issue 11's bar: worst <= 0.60, mean
  <= 0.52; with the suggested examples worst <= 0.65).

The last line stays ``ebdt/dt=R`` (the classic cases), preceded by
``held-out worst=... mean=... suggested worst=...``.

    python bench/truth.py                         # classic 0-2 x 2, broad 0-7 + 100-103 (~1 min)
    python bench/truth.py --seeds 0 3 --twist opposite --frames 16
    python bench/truth.py --markdown              # also the README tables
    python bench/truth.py --no-classic --broad-seeds 0 1   # the broad benchmark only
    python bench/truth.py --set blend.params.smooth=0.03   # any graph override, every run

Nothing is tuned per seed: every parameter is the graph's default.
"""

from __future__ import annotations

import argparse
import dataclasses
import itertools
import sys
import time
from dataclasses import dataclass, field

import numpy as np
from sklearn.metrics import adjusted_rand_score

from ebdt.nodes.blend import corrections
from ebdt.nodes.geometry import polar
from ebdt.runner import Graph, load_graph, run
from ebdt.runner import node as node_api

GRAPH = "demo"
"""The graph measured (graphs/demo.yaml: the creature through the example-based method)."""
DEFAULT = "polar_exp/right"
"""The graph's own blend (graphs/ebdt.yaml and demo.yaml defaults)."""
RATIO_BOUND = 0.6
"""Requirement: default error <= RATIO_BOUND x dt's on the non-example frames."""
KEY_BOUND = 1e-6
"""Requirement: largest relative error at the example frames."""


@dataclass(frozen=True)
class Method:
    """One compared method: how it is added to the graph.

    Attributes
    ----------
    name : label in the tables
    variant : registered blend node (None: plain deformation transfer)
    side : blend ``side`` parameter (None for dt and pyun)
    """

    name: str
    variant: str | None
    side: str | None

    @property
    def slug(self) -> str:
        """Graph-node-name form of ``name``."""
        return self.name.replace("/", "_")

    @property
    def reconstructs(self) -> bool:
        """Whether the method blends (then ``reconstruct.poisson`` follows its gradients)."""
        return self.variant is not None


METHODS: tuple[Method, ...] = (
    Method("dt", None, None),
    Method("pyun", "blend.displacement", None),
    Method("linear/right", "blend.linear", "right"),
    Method("linear/left", "blend.linear", "left"),
    Method("polar_exp/left", "blend.polar_exp", "left"),
    Method(DEFAULT, "blend.polar_exp", "right"),
)


@dataclass
class Measured:
    """One (case, seed): figures per method (errors are fractions of the bbox diagonal).

    Attributes
    ----------
    error : method -> mean error over the non-example frames
    key_error : method -> largest vertex error over the example frames
    ms : method -> {"blend": ms/frame, "reconstruct": ms/frame} of its own nodes
    stages : default graph node -> ms per frame (seconds / frames)
    ari : adjusted Rand index of the segmentation vs the true parts
    angle : side -> largest rotation angle between two key corrections over faces (deg)
    angle_p90 : side -> 90th percentile over faces of that angle (deg)
    """

    twist: str
    seed: int
    faces: int
    frames: int
    keys: list[int]
    parts: int
    patches: int
    error: dict[str, float] = field(default_factory=dict)
    key_error: dict[str, float] = field(default_factory=dict)
    ms: dict[str, dict[str, float]] = field(default_factory=dict)
    stages: dict[str, float] = field(default_factory=dict)
    ari: float = 0.0
    angle: dict[str, float] = field(default_factory=dict)
    angle_p90: dict[str, float] = field(default_factory=dict)
    seconds: float = 0.0

    def ratio(self, method: str) -> float:
        """Non-example error of ``method`` over dt's."""
        return self.error[method] / self.error["dt"]


# --------------------------------------------------------------------------- the graph


def _variant_overrides(graph: Graph, method: Method) -> list[str]:
    """``--set`` strings adding ``method`` as nodes wired like the graph's ``blend``.

    Adds ``blend_<slug>`` and ``reconstruct_<slug>`` (every blend outputs gradients),
    ``contacts_<slug>`` when the graph's result goes through ``contacts`` (the examples as
    key frames, planted contacts), and ``evaluate_<slug>`` (``evaluate.truth`` wired like
    ``evaluate_ebdt``).
    """
    blend, reconstruct, evaluate = (
        graph.nodes[n] for n in ("blend", "reconstruct", "evaluate_ebdt")
    )
    name = f"blend_{method.slug}"
    sets = [f"{name}.node={method.variant}"]
    sets += [f"{name}.inputs.{port}={wire}" for port, wire in blend.inputs.items()]
    if method.side is not None:
        sets.append(f"{name}.params.side={method.side}")
        # the graph's other blend parameters (smooth): the gradient blends differ only in
        # their blend law; pyun stays Pyun et al.'s (per patch)
        accepted = node_api.registry()[str(method.variant)].params
        for key, value in blend.params.items():
            if key != "side" and key in accepted:
                sets.append(f"{name}.params.{key}={value}")
    result = name
    if method.reconstructs:
        result = f"reconstruct_{method.slug}"
        sets.append(f"{result}.node={reconstruct.variant}")
        for port, wire in reconstruct.inputs.items():
            sets.append(f"{result}.inputs.{port}={name if wire.node == 'blend' else wire}")
    placed = evaluate.inputs["result"].node
    if placed == "contacts":  # the graph's last step (key frames, planted contacts) too
        contacts = f"contacts_{method.slug}"
        sets.append(f"{contacts}.node={graph.nodes['contacts'].variant}")
        for port, wire in graph.nodes["contacts"].inputs.items():
            sets.append(f"{contacts}.inputs.{port}={result if port == 'result' else wire}")
        result = contacts
    sets.append(f"evaluate_{method.slug}.node={evaluate.variant}")
    for port, wire in evaluate.inputs.items():
        source = result if wire.node == placed else wire
        sets.append(f"evaluate_{method.slug}.inputs.{port}={source}")
    return sets


def _only(graph: Graph, keep: list[str]) -> Graph:
    """``graph`` restricted to ``keep`` and what they depend on (no pictures or files)."""
    names = set(keep).union(*(graph.upstream(n) for n in keep))
    nodes = {n: v for n, v in graph.nodes.items() if n in names}
    return dataclasses.replace(graph, nodes=nodes, outputs={})


def _evaluators(graph: Graph) -> dict[str, tuple[str, list[str]]]:
    """Method -> (its evaluate node, its own blend / reconstruct nodes)."""
    default = graph.nodes["blend"]
    label = f"{default.variant.removeprefix('blend.')}/{default.params.get('side')}"
    if label != DEFAULT:
        raise RuntimeError(f"{GRAPH}.yaml's blend is {label}, the bench expects {DEFAULT}")
    out = {"dt": ("evaluate_dt", []), DEFAULT: ("evaluate_ebdt", ["blend", "reconstruct"])}
    for m in METHODS:
        if m.name not in out:
            own = [f"blend_{m.slug}"] + ([f"reconstruct_{m.slug}"] if m.reconstructs else [])
            out[m.name] = (f"evaluate_{m.slug}", own)
    return out


# --------------------------------------------------------------------------- figures


def correction_angles(
    target_V: np.ndarray, faces: np.ndarray, key_T: np.ndarray, key_E: np.ndarray, side: str
) -> np.ndarray:
    """Per face, the largest rotation angle between two key frames' corrections.

    Parameters
    ----------
    target_V : (V, 3) float64, target reference
    faces : (F, 3) int64
    key_T, key_E : (K, V, 3) float64, transferred key models and their examples
    side : "right" or "left", the frame the corrections live in (``blend.corrections``)

    Returns
    -------
    (F,) float64, degrees: per face f, the max over key pairs (j, k) of the angle of
    R_jf^T R_kf, R the rotation factor (polar decomposition) of the correction.
    """
    R, _ = polar(corrections(target_V, key_T, key_E, faces, side))  # (K, F, 3, 3)
    worst = np.zeros(len(faces))
    for j, k in itertools.combinations(range(len(R)), 2):  # a few key pairs
        trace = np.einsum("fab,fab->f", R[j], R[k])  # tr(R_j^T R_k)
        angle = np.degrees(np.arccos(np.clip((trace - 1.0) / 2.0, -1.0, 1.0)))
        np.maximum(worst, angle, out=worst)
    return worst


def measure(
    seed: int,
    twist: str = "same",
    *,
    frames: int | None = None,
    resolution: int | None = None,
    backend: str = "loky",
    jobs: int | None = None,
    overrides: tuple[str, ...] = (),
) -> Measured:
    """Run every method on one creature through the demo graph and measure it.

    Parameters
    ----------
    seed, twist : the creature's ``seed`` and ``twist`` parameters
    frames, resolution : creature parameters; None keeps the graph's
    backend, jobs : ``ebdt.runner.run`` options
    overrides : extra ``--set`` strings for the graph (``--set`` on the command line)

    Returns
    -------
    Measured
    """
    start = time.perf_counter()
    case = [f"creature.params.seed={seed}", f"creature.params.twist={twist}", *overrides]
    if frames is not None:
        case.append(f"creature.params.frames={frames}")
    if resolution is not None:
        case.append(f"creature.params.resolution={resolution}")
    plain = load_graph(GRAPH, case)
    extra = [m for m in METHODS if m.variant is not None and m.name != DEFAULT]
    sets = case + [s for m in extra for s in _variant_overrides(plain, m)]
    graph = load_graph(GRAPH, sets)
    evaluators = _evaluators(graph)
    graph = _only(graph, [e for e, _ in evaluators.values()] + ["segmentation"])
    result = run(graph, cache=None, backend=backend, jobs=jobs, progress=False)

    examples = result.value("creature", "examples")
    target = result.value("creature", "target")
    transferred = result.value("transfer")
    keys = list(examples.numbers)
    labels = np.asarray(result.value("creature", "labels"))
    segmentation = result.value("segmentation")
    count = len(transferred.numbers)
    m = Measured(
        twist, seed, len(target.faces), count, keys, int(labels.max()) + 1, segmentation.count
    )
    for name, (evaluate, own) in evaluators.items():
        metrics = result.value(evaluate)
        numbers = metrics["frames"]
        m.error[name] = float(
            np.mean([e for n, e in zip(numbers, metrics["mean"], strict=True) if n not in keys])
        )
        m.key_error[name] = float(
            max(e for n, e in zip(numbers, metrics["max"], strict=True) if n in keys)
        )
        m.ms[name] = {n.split("_")[0]: 1e3 * result.summary[n].seconds / count for n in own}
    for name in graph.upstream("evaluate_ebdt"):
        m.stages[name] = 1e3 * result.summary[name].seconds / count
    m.ari = float(adjusted_rand_score(labels, segmentation.labels))
    key_T = np.stack([transferred[k] for k in keys])
    key_E = np.stack([examples[k] for k in keys])
    for side in ("right", "left"):
        angle = correction_angles(target.vertices, target.faces, key_T, key_E, side)
        m.angle[side] = float(angle.max())
        m.angle_p90[side] = float(np.percentile(angle, 90))
    m.seconds = time.perf_counter() - start
    return m


# --------------------------------------------------------------------------- reports


def table(m: Measured) -> str:
    """The text table of one (case, seed)."""
    lines = [
        f"twist {m.twist}, seed {m.seed}: {m.faces} faces, {m.frames} frames, key frames "
        f"{m.keys}; {m.parts} true parts -> {m.patches} patches, ARI {m.ari:.3f}; "
        f"key corrections differ by up to {m.angle['right']:.0f} deg right "
        f"(>= {m.angle_p90['right']:.0f} deg on 10 % of the faces), {m.angle['left']:.0f} deg "
        f"left ({m.angle_p90['left']:.0f}); {m.seconds:.1f} s",
        f"  {'method':17s} {'error %':>9s} {'/ dt':>6s} {'key max %':>10s} "
        f"{'blend ms/fr':>11s} {'reconstr ms/fr':>14s}",
    ]
    for method in METHODS:
        name = method.name
        ms = m.ms[name]
        blend = f"{ms['blend']:.1f}" if "blend" in ms else "-"
        rec = f"{ms['reconstruct']:.1f}" if "reconstruct" in ms else "-"
        star = "*" if name == DEFAULT else " "
        lines.append(
            f"  {name + star:17s} {100 * m.error[name]:9.4f} {m.ratio(name):6.3f} "
            f"{100 * m.key_error[name]:10.2e} {blend:>11s} {rec:>14s}"
        )
    stages = ", ".join(f"{n} {t:.1f}" for n, t in m.stages.items())
    lines.append(f"  default graph, ms per frame: {stages}")
    return "\n".join(lines)


def markdown(results: list[Measured]) -> str:
    """One markdown table of every (case, seed): error % of the bbox diagonal (ratio to dt)."""
    names = [m.name for m in METHODS]
    head = [
        "case",
        "seed",
        *[n + (" (default)" if n == DEFAULT else "") for n in names],
        "ARI",
        "key frames max",
    ]
    rows = ["| " + " | ".join(head) + " |", "|" + "---|" * len(head)]
    for m in results:
        cells = [m.twist, str(m.seed)]
        cells += [f"{100 * m.error[n]:.3f} ({m.ratio(n):.2f})" for n in names]
        cells += [f"{m.ari:.2f}", f"{100 * m.key_error[DEFAULT]:.0e} %"]
        rows.append("| " + " | ".join(cells) + " |")
    rows.append("")
    rows.append(
        "Mean vertex error on the non-example frames, % of the target's bounding-box "
        "diagonal (ratio to plain deformation transfer); `python bench/truth.py`."
    )
    return "\n".join(rows)


def requirements(results: list[Measured]) -> list[tuple[bool, str]]:
    """The brief's requirements, each (holds, what was measured)."""
    checks: list[tuple[bool, str]] = []
    for m in results:
        where = f"twist {m.twist} seed {m.seed}"
        r = m.ratio(DEFAULT)
        checks.append((r <= RATIO_BOUND, f"{where}: default / dt = {r:.3f} <= {RATIO_BOUND}"))
        checks.append(
            (
                m.error[DEFAULT] < m.error["pyun"],
                f"{where}: default {100 * m.error[DEFAULT]:.4f} % "
                f"< pyun {100 * m.error['pyun']:.4f} %",
            )
        )
        checks.append(
            (
                m.key_error[DEFAULT] <= KEY_BOUND,
                f"{where}: example frames reproduced, "
                f"max {m.key_error[DEFAULT]:.1e} <= {KEY_BOUND:g}",
            )
        )
        if m.twist == "opposite":
            p, q = m.error[DEFAULT], m.error["linear/right"]
            checks.append(
                (p < q, f"{where}: {DEFAULT} {100 * p:.4f} % < linear/right {100 * q:.4f} %")
            )
            checks.append(
                (
                    m.angle["right"] >= 45.0,
                    f"{where}: key corrections differ by {m.angle['right']:.0f} deg >= 45",
                )
            )
    return checks


def notes(results: list[Measured]) -> list[str]:
    """Figures worth reading next to the requirements (not requirements themselves)."""
    out = []
    for m in results:
        p, q = m.error["polar_exp/left"], m.error["linear/left"]
        out.append(
            f"twist {m.twist} seed {m.seed}: side left: polar_exp {100 * p:.4f} % "
            f"{'<' if p < q else '>='} linear {100 * q:.4f} % (dt {100 * m.error['dt']:.4f} %)"
        )
    return out


# --------------------------------------------------------------------------- broad


TUNING_SEEDS: tuple[int, ...] = tuple(range(8))
"""Broad-benchmark seeds our choices were tuned on."""
HELD_OUT_SEEDS: tuple[int, ...] = (100, 101, 102, 103)
"""Broad-benchmark seeds never looked at while tuning (issue 11's bar is checked on them)."""
FEATURE_VARIANTS: tuple[str, ...] = (
    "parameterize.patch_rotations",
    "parameterize.relative_rotations",
)
"""The pose features compared (the graph's own ``features`` node is one of them)."""
SUGGESTED = "suggested"
"""Label of the default pipeline with the examples at ``examples.suggest``'s frames."""
HELD_OUT_BOUNDS = {"worst": 0.60, "mean": 0.52, SUGGESTED: 0.65}
"""Issue 11's bar on the held-out seeds."""


@dataclass
class Broad:
    """One broad-benchmark seed: errors (fractions of the bbox diagonal) per method.

    Attributes
    ----------
    error : method -> mean error over the non-example frames ("dt", each feature variant,
        ``SUGGESTED``: over the frames that are not its own examples)
    keys : the generator's example frames
    suggested : the frames ``examples.suggest`` chose
    default : the graph's own feature variant
    """

    seed: int
    frames: int
    keys: list[int]
    suggested: list[int]
    default: str
    error: dict[str, float] = field(default_factory=dict)
    seconds: float = 0.0

    def ratio(self, method: str) -> float:
        """Non-example error of ``method`` over dt's."""
        return self.error[method] / self.error["dt"]


def _clone(graph: Graph, names: list[str], suffix: str, rewire: dict[str, str]) -> list[str]:
    """``--set`` strings copying graph nodes ``names`` as ``<name>_<suffix>``.

    Inputs wired to a copied node follow the copy; ``rewire`` maps a wire (``node.port``)
    to what the copies read instead.
    """
    sets = []
    for name in names:
        node_ = graph.nodes[name]
        copy = f"{name}_{suffix}"
        sets.append(f"{copy}.node={node_.variant}")
        for key, value in node_.params.items():
            sets.append(f"{copy}.params.{key}={'null' if value is None else value}")
        for port, wire in node_.inputs.items():
            target = str(wire)
            if wire.node in names:
                target = target.replace(wire.node, f"{wire.node}_{suffix}", 1)
            elif target in rewire:
                target = rewire[target]
            sets.append(f"{copy}.inputs.{port}={target}")
    return sets


def measure_broad(
    seed: int, *, backend: str = "loky", jobs: int | None = None, overrides: tuple[str, ...] = ()
) -> Broad:
    """The broad benchmark on one seed (see the module text).

    One graph run: graphs/demo.yaml with the creature's ``variety`` on, plus a copy of
    the pose pipeline (features, weights, blend, reconstruct, contacts, evaluate) per other
    feature variant, and one whose examples are the truth at ``examples.suggest``'s
    frames (``examples.select`` of ``creature.truth``). ``overrides``: extra ``--set``
    strings, applied before the copies are made (so the copies take them too).
    """
    from ebdt.nodes.synthetic.variety import variety

    start = time.perf_counter()
    frames = variety(seed).frames
    case = [
        f"creature.params.seed={seed}",
        "creature.params.variety=true",
        f"creature.params.frames={frames}",
        *overrides,
    ]
    plain = load_graph(GRAPH, case)
    default = plain.nodes["features"].variant
    pipeline = ["features", "weights", "blend", "reconstruct", "evaluate_ebdt"]
    if plain.nodes["evaluate_ebdt"].inputs["result"].node == "contacts":
        pipeline.insert(-1, "contacts")  # the graph's last step (key frames, contacts) too
    sets = list(case)
    evaluators = {"dt": "evaluate_dt", default: "evaluate_ebdt"}
    for k, variant in enumerate(v for v in FEATURE_VARIANTS if v != default):
        copies = _clone(plain, pipeline, f"v{k}", {})
        copies[0] = f"features_v{k}.node={variant}"
        sets += [c for c in copies if not c.startswith(f"features_v{k}.params.")]
        evaluators[variant] = f"evaluate_ebdt_v{k}"
    sets += [
        "suggest.node=examples.suggest",
        "suggest.inputs.features=features",
        "suggest.params.count=3",
        "suggested_examples.node=examples.select",
        "suggested_examples.inputs.frames=creature.truth",
        "suggested_examples.inputs.keys=suggest",
    ]
    sets += _clone(
        plain,
        pipeline[1:],
        "s",
        {str(plain.nodes["weights"].inputs["examples"]): "suggested_examples"},
    )
    evaluators[SUGGESTED] = "evaluate_ebdt_s"
    graph = _only(load_graph(GRAPH, sets), list(evaluators.values()))
    result = run(graph, cache=None, backend=backend, jobs=jobs, progress=False)
    keys = list(result.value("creature", "examples").numbers)
    suggested = [int(k) for k in np.asarray(result.value("suggest"))]
    b = Broad(seed, frames, keys, suggested, default)
    for name, evaluate in evaluators.items():
        own = suggested if name == SUGGESTED else keys
        metrics = result.value(evaluate)
        pairs = zip(metrics["frames"], metrics["mean"], strict=True)
        b.error[name] = float(np.mean([e for n, e in pairs if n not in own]))
    b.seconds = time.perf_counter() - start
    return b


def _short(variant: str) -> str:
    return variant.removeprefix("parameterize.")


def broad_methods(results: list[Broad]) -> list[str]:
    """Methods in table order: the default features first, the others, then suggested."""
    default = results[0].default
    return [default, *(v for v in FEATURE_VARIANTS if v != default), SUGGESTED]


def broad_table(title: str, results: list[Broad]) -> str:
    """Per-seed ebdt/dt of every method, then the worst and the mean."""
    methods = broad_methods(results)
    names = [_short(m) + (" *" if m == results[0].default else "") for m in methods]
    lines = [
        title,
        f"  {'seed':>4s} {'frames':>6s} {'keys':>12s} {'dt %':>7s} "
        + " ".join(f"{n:>20s}" for n in names)
        + f" {'suggested keys':>16s}",
    ]
    for b in results:
        lines.append(
            f"  {b.seed:4d} {b.frames:6d} {' '.join(map(str, b.keys)):>12s} "
            f"{100 * b.error['dt']:7.3f} "
            + " ".join(f"{b.ratio(m):20.3f}" for m in methods)
            + f" {' '.join(map(str, sorted(b.suggested))):>16s}"
        )
    for label, reduce in (("worst", max), ("mean", lambda r: float(np.mean(r)))):
        cells = " ".join(f"{reduce([b.ratio(m) for b in results]):20.3f}" for m in methods)
        lines.append(f"  {label:>4s} {'':6s} {'':>12s} {'':7s} {cells}")
    return "\n".join(lines)


def broad_markdown(title: str, results: list[Broad]) -> str:
    """The broad table as markdown (ebdt/dt per seed, worst, mean)."""
    methods = broad_methods(results)
    head = ["seed", "frames", "dt %", *[f"`{_short(m)}`" for m in methods]]
    head[3] += " (default)"
    rows = [f"**{title}**", "", "| " + " | ".join(head) + " |", "|" + "---|" * len(head)]
    for b in results:
        cells = [str(b.seed), str(b.frames), f"{100 * b.error['dt']:.3f}"]
        rows.append("| " + " | ".join(cells + [f"{b.ratio(m):.2f}" for m in methods]) + " |")
    for label, reduce in (("worst", max), ("mean", lambda r: float(np.mean(r)))):
        cells = [f"**{label}**", "", ""] + [
            f"{reduce([b.ratio(m) for b in results]):.2f}" for m in methods
        ]
        rows.append("| " + " | ".join(cells) + " |")
    return "\n".join(rows)


def main(argv: list[str] | None = None) -> int:
    """Command line: see the module text."""
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--seeds", type=int, nargs="+", default=[0, 1, 2])
    parser.add_argument(
        "--twist",
        nargs="+",
        choices=("same", "opposite"),
        default=["same", "opposite"],
        help="cases, each its own tables",
    )
    parser.add_argument("--frames", type=int, help="creature frames (default: the graph's)")
    parser.add_argument("--resolution", type=int, help="creature resolution (graph's default)")
    parser.add_argument("--backend", default="loky")
    parser.add_argument("--jobs", type=int)
    parser.add_argument("--markdown", action="store_true", help="also print the README table")
    parser.add_argument("--no-classic", action="store_true", help="the broad benchmark only")
    parser.add_argument(
        "--set",
        dest="overrides",
        action="append",
        default=[],
        metavar="NODE.params.NAME=VALUE",
        help="graph override for every run, as ebdt run --set (repeatable), e.g. "
        "blend.params.smooth=0.03 or weights.params.beta_auto=loo",
    )
    parser.add_argument(
        "--broad-seeds", type=int, nargs="*", default=list(TUNING_SEEDS), help="tuning seeds"
    )
    parser.add_argument(
        "--held-out-seeds", type=int, nargs="*", default=list(HELD_OUT_SEEDS), help="held out"
    )
    args = parser.parse_args(argv)

    results: list[Measured] = []
    for twist in [] if args.no_classic else args.twist:
        for seed in args.seeds:
            m = measure(
                seed,
                twist,
                frames=args.frames,
                resolution=args.resolution,
                backend=args.backend,
                jobs=args.jobs,
                overrides=tuple(args.overrides),
            )
            results.append(m)
            print(table(m), flush=True)
            print()
    if args.markdown and results:
        print(markdown(results))
        print()
    checks = requirements(results)
    for holds, text in checks:
        print(f"{'ok  ' if holds else 'FAIL'} {text}")
    for text in notes(results):
        print(f"note {text}")
    broad: dict[str, list[Broad]] = {}
    for label, seeds in (("tuning", args.broad_seeds), ("held-out", args.held_out_seeds)):
        for seed in seeds:
            b = measure_broad(
                seed, backend=args.backend, jobs=args.jobs, overrides=tuple(args.overrides)
            )
            broad.setdefault(label, []).append(b)
            print(f"broad {label} seed {seed}: {b.seconds:.1f} s", file=sys.stderr, flush=True)
        if broad.get(label):
            title = f"broad benchmark, {label} seeds (ebdt/dt; * = the graph's default)"
            print(broad_table(title, broad[label]))
            print()
            if args.markdown:
                print(broad_markdown(f"{label} seeds", broad[label]))
                print()
    held = broad.get("held-out", [])
    if held:
        default = held[0].default
        worst = max(b.ratio(default) for b in held)
        mean = float(np.mean([b.ratio(default) for b in held]))
        suggested = max(b.ratio(SUGGESTED) for b in held)
        bounds = HELD_OUT_BOUNDS
        for holds, text in (
            (worst <= bounds["worst"], f"held-out worst {worst:.3f} <= {bounds['worst']}"),
            (mean <= bounds["mean"], f"held-out mean {mean:.3f} <= {bounds['mean']}"),
            (
                suggested <= bounds[SUGGESTED],
                f"held-out worst with suggested examples {suggested:.3f} <= {bounds[SUGGESTED]}",
            ),
        ):
            print(f"{'ok  ' if holds else 'FAIL'} {text}")
        print(f"held-out worst={worst:.3f} mean={mean:.3f} suggested worst={suggested:.3f}")
    first = [m for m in results if m.twist == args.twist[0]]
    if first:
        worst = max(m.ratio(DEFAULT) for m in first)
        print(f"ebdt/dt={worst:.3f}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
