"""The framework's promises on the real pipeline (graphs/demo.yaml), not on toy nodes.

- a second identical run computes nothing;
- changing one parameter recomputes exactly that node and its descendants, and the values
  they read that the graph does not keep (``cache: recompute``: transfer's frames);
- the process pool gives bit-identical results to the sequential backend.
"""

from __future__ import annotations

from pathlib import Path

import pytest

from ebdt.runner import run

pytestmark = pytest.mark.slow  # end-to-end runs: env C (the lowest versions) leaves them to env A

SMALL = ["creature.params.frames=8"]

BLEND_AND_DESCENDANTS = {
    "blend",
    "reconstruct",
    "contacts",
    "evaluate_ebdt",
    "write",
    "write_metrics_ebdt",
    "quality",
    "write_quality",
    "picture_comparison",
    "picture_error_ebdt",
}


def computed(result) -> set[str]:
    """Names of the nodes that computed anything in a run."""
    return {name for name, row in result.summary_json()["nodes"].items() if row["computed"]}


@pytest.fixture(scope="module")
def warm(tmp_path_factory) -> tuple[Path, Path]:
    """A cache folder holding one sequential run of the small demo."""
    folder = tmp_path_factory.mktemp("demo")
    cache, out = folder / "cache", folder / "out"
    first = run("demo", overrides=SMALL, cache=cache, out=out, backend="sequential", progress=False)
    assert computed(first) == set(first.summary_json()["nodes"])
    return cache, out


def test_second_identical_run_computes_nothing(warm):
    cache, out = warm
    again = run("demo", overrides=SMALL, cache=cache, out=out, backend="sequential", progress=False)
    assert computed(again) == set()


@pytest.mark.parametrize(
    "override", ["blend.params.side=left", "blend.node=blend.linear"], ids=["param", "variant"]
)
def test_one_change_recomputes_exactly_the_node_and_its_descendants(warm, override):
    cache, out = warm
    changed = run(
        "demo",
        overrides=[*SMALL, override],
        cache=cache,
        out=out,
        backend="sequential",
        progress=False,
    )
    # blend reads transfer's frames, which ebdt.yaml does not keep (one copy of the
    # animation in the cache: reconstruct's): they are recomputed for it, nothing else
    assert computed(changed) == BLEND_AND_DESCENDANTS | {"transfer"}
    assert "cache: recompute" in changed.summary["transfer"].why


def test_process_pool_is_bit_identical_to_sequential(warm, tmp_path):
    cache, out = warm
    sequential = run(
        "demo", overrides=SMALL, cache=cache, out=out, backend="sequential", progress=False
    ).value("contacts")
    pooled = run(
        "demo",
        overrides=SMALL,
        cache=tmp_path / "cache",
        out=tmp_path / "out",
        backend="loky",
        jobs=2,
        adaptive=False,
        progress=False,
    ).value("contacts")
    assert pooled.numbers == sequential.numbers
    for frame in sequential:
        assert pooled[frame].tobytes() == sequential[frame].tobytes()
