"""graphs/cat-lion.yaml end to end: Sumner's published lion reproduced, correspondence cached."""

from __future__ import annotations

import pytest

from ebdt.runner import run

pytestmark = pytest.mark.slow  # end-to-end runs: env C (the lowest versions) leaves them to env A


def test_cat_lion_graph_reproduces_sumner_and_caches_the_correspondence(
    sumner, tmp_path, monkeypatch
):
    monkeypatch.setenv("EBDT_DATA", str(sumner.parent))
    options = dict(
        cache=tmp_path / "cache", out=tmp_path / "out", backend="sequential", progress=False
    )
    first = run("cat-lion", **options)
    metrics = first.value("evaluate")
    # of the lion's bounding-box diagonal; measured 0.00540 / 0.0396 (bench/cat_lion.py)
    assert metrics["overall_mean"] <= 0.0056
    assert metrics["overall_max"] <= 0.0400
    assert (tmp_path / "out" / "frame_009.obj").is_file()  # source frame numbers kept

    # Anything downstream changes: the correspondence is reused, never refitted.
    again = run("cat-lion", overrides=["transfer.params.anchor=none"], **options)
    rows = again.summary_json()["nodes"]
    assert rows["correspondence"] == {**rows["correspondence"], "computed": 0, "cached": 1}
    assert rows["transfer"]["computed"] == 9
    assert again.summary["correspondence"].why == "cached"
