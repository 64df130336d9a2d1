"""The run report: the demo's page opened in headless Chromium, and its metrics tables."""

from __future__ import annotations

import json
import os
import re
import shutil
import subprocess
from pathlib import Path

import pytest

from ebdt.runner.report import render_value, sparkline

BROWSERS = ("chromium", "chromium-browser", "google-chrome", "chrome")
SMALL_DEMO = (
    "--set", "creature.params.frames=4",
    "--set", "creature.params.resolution=1",
    "--backend", "sequential",
    "-q",
)  # fmt: skip


def browser() -> str:
    """The headless browser; missing is a failure in CI (or EBDT_REQUIRE_DATA=1)."""
    for name in BROWSERS:
        found = shutil.which(name)
        if found:
            return found
    message = "no chromium found (Debian: apt-get install -y chromium)"
    if os.environ.get("EBDT_REQUIRE_DATA") == "1" or os.environ.get("CI") == "true":
        pytest.fail(message)
    pytest.skip(message)


def loaded_images(page: Path, profile: Path) -> tuple[int, int]:
    """(images loaded, images in the page) as the page's own script counts them after the
    load event, read from the DOM Chromium dumps."""
    command = [
        browser(),
        "--headless",
        "--no-sandbox",
        "--disable-gpu",
        "--disable-quic",
        "--no-first-run",
        "--disable-background-networking",
        "--disable-component-update",
        "--disable-sync",
        f"--user-data-dir={profile}",
        "--dump-dom",
        page.as_uri(),
    ]
    done = subprocess.run(command, capture_output=True, text=True, timeout=120)
    assert done.returncode == 0, done.stderr[-2000:]
    body = re.search(r"<body[^>]*>", done.stdout)
    assert body, done.stdout[:2000]
    total = re.search(r'data-images-total="(\d+)"', body.group(0))
    loaded = re.search(r'data-images-loaded="(\d+)"', body.group(0))
    assert total and loaded, f"the page's script did not run: {body.group(0)}"
    return int(loaded.group(1)), int(total.group(1))


@pytest.mark.slow
def test_demo_report_opens_with_every_picture(tmp_path, cli):
    out, cache = tmp_path / "demo", tmp_path / "cache"
    status, stdout, err = cli("demo", "--out", out, "--cache", cache, *SMALL_DEMO, cwd=tmp_path)
    assert status == 0, err
    assert "report:" in stdout
    pictures = sorted(p.name for p in out.rglob("*.png") if "report" not in p.parts)
    assert pictures  # the demo's sinks draw pictures
    page = out / "report" / "index.html"
    text = page.read_text()
    # every sink picture is in the report folder, referenced relatively
    sources = re.findall(r'<img[^>]* src="([^"]+)"', text)
    assert sorted(Path(s).name for s in sources if s != "graph.png") == pictures
    assert all(not s.startswith(("/", "file:")) for s in sources)
    # metrics: the figures the demo also wrote as JSON
    written = json.loads((out / "metrics-dt.json").read_text())
    assert f"{written['overall_mean']:.4g}" in text
    assert "evaluate_ebdt" in text and "quality" in text
    # a second run takes everything from the cache, and its report says so
    status, _, err = cli(
        "run", "demo", "--out", out, "--cache", cache, "--report", tmp_path / "again",
        *SMALL_DEMO, cwd=tmp_path,
    )  # fmt: skip
    assert status == 0, err
    again = (tmp_path / "again" / "index.html").read_text()
    states = re.findall(r'<span class="st"[^>]*>([a-z ]+)</span></td>', again)
    assert states and set(states) == {"cached"}
    # moved elsewhere, the folder still shows every picture
    moved = tmp_path / "elsewhere" / "report"
    shutil.move(out / "report", moved)
    assert not list(moved.rglob("*.tmp"))
    loaded, total = loaded_images(moved / "index.html", tmp_path / "profile")
    assert total == len(pictures) + 1  # the sinks' pictures and the graph
    assert loaded == total


def test_metrics_tables():
    value = {
        "frames": [3, 4, 5],
        "mean": [1.0, 2.0, 6.0],
        "units": "metres",
        "nested": {"count": 7},
    }
    text = render_value(value)
    row = re.search(r"<tr><th>mean</th>(.*?)</tr>", text).group(1)
    cells = re.findall(r'<td class="n">([^<]+)</td>', row)
    assert cells == ["1", "3", "6"]  # min, mean, max
    assert "<td>metres</td>" in text and "<h4>nested</h4>" in text and "<td>7</td>" in text
    assert "<svg" in row
    # the plot: first point lower left, highest value at the top
    line = sparkline([0, 1], [0.0, 1.0], width=100, height=20)
    points = re.search(r'points="([^"]+)"', line).group(1).split()
    (x0, y0), (x1, y1) = (tuple(map(float, p.split(","))) for p in points)
    assert x0 < x1 and y0 > y1
    assert "&lt;b&gt;" in render_value({"name": "<b>"})
