"""Pictures: the rasterizer against hand-computed coverage, the camera, and PNGs of the
requested size with real content; nodes write their files atomically."""

from __future__ import annotations

import importlib
from pathlib import Path

import matplotlib.image as mpimg
import numpy as np
import pytest
import trimesh
from matplotlib.colors import rgb_to_hsv

from ebdt.nodes import render
from ebdt.nodes.evaluate import truth_error
from ebdt.nodes.render import layout
from ebdt.nodes.types import Mesh, Segmentation
from ebdt.runner import node as node_api
from ebdt.runner.types import Frames


def _sphere() -> Mesh:
    sphere = trimesh.creation.icosphere(subdivisions=2)
    return Mesh(sphere.vertices, sphere.faces, "sphere")


def _png(path: Path) -> np.ndarray:
    assert path.is_file() and path.stat().st_size > 1000
    return mpimg.imread(path)[..., :3]


def _non_uniform(image: np.ndarray) -> bool:
    return float(image.std()) > 0.05 and len(np.unique(image.reshape(-1, 3), axis=0)) > 50


# ------------------------------------------------------------------ rasterizer, camera


def test_rasterizer_covers_the_pixels_whose_centres_are_inside():
    X = np.array([[0.0, 0.0], [4.0, 0.0], [0.0, 4.0]])
    face, bary, z = render.rasterize(X, np.zeros(3), np.array([[0, 1, 2]]), 5, 5)
    rows, cols = np.indices((5, 5))
    inside = (cols + 0.5) + (rows + 0.5) <= 4  # the hypotenuse x + y = 4
    assert np.array_equal(face >= 0, inside)
    # pixel (0, 0): centre (0.5, 0.5) = 0.75 A + 0.125 B + 0.125 C
    assert np.allclose(bary[0, 0], [0.75, 0.125, 0.125])
    assert np.all(np.isneginf(z[~inside]))


def test_zbuffer_keeps_the_nearest_face_whatever_the_order():
    quad = np.array([[0.0, 0.0], [8.0, 0.0], [8.0, 8.0], [0.0, 8.0]])
    X = np.vstack([quad, quad])
    depth = np.array([0.0] * 4 + [1.0] * 4)  # second square nearer
    F = np.array([[0, 1, 2], [0, 2, 3], [4, 5, 6], [4, 6, 7]])
    for order in (F, F[::-1]):
        face, _, z = render.rasterize(X, depth, order, 8, 8)
        assert set(np.unique(order[face.ravel()][:, 0])) == {4}
        assert np.all(z == 1.0)


def test_view_basis_is_a_right_handed_rotation():
    for view in (render.View(), render.View(0, 0, "y"), render.View(120, -30, "z")):
        B = view.basis()
        assert np.allclose(B @ B.T, np.eye(3))
        assert np.linalg.det(B) == pytest.approx(1.0)
    assert np.allclose(render.View(0, 0, "y").basis()[2], [0, 0, 1])  # front: from +z
    assert np.allclose(render.View(0, 90, "z").basis()[2], [0, 0, 1])  # from above
    assert np.allclose(render.View(0, 0, "z").basis()[1], [0, 0, 1])  # z is up on screen


# ------------------------------------------------------------------ pictures


def test_render_meshes_exact_size_and_one_scale(tmp_path):
    sphere = _sphere()
    small = sphere.vertices
    big = 2 * sphere.vertices + [5.0, 0.0, 0.0]  # twice as large, elsewhere
    path = render.render_meshes(
        [("small", small, sphere.faces, None), ("big", big, sphere.faces, None)],
        tmp_path / "two.png",
        size=(500, 260),
    )
    image = _png(path)
    assert image.shape[:2] == (260, 500)
    assert _non_uniform(image)
    covered = (image < 0.97).any(axis=2)
    left, right = covered[:, :250].sum(), covered[:, 250:].sum()
    assert right / left == pytest.approx(4.0, rel=0.1)  # shared scale: area ratio 2^2


def test_render_meshes_face_colours_show(tmp_path):
    sphere = _sphere()
    colours = np.zeros((len(sphere.faces), 3))
    colours[:, 0] = 1.0  # pure red
    image = _png(
        render.render_meshes([("", sphere.vertices, sphere.faces, colours)], tmp_path / "r.png")
    )
    hsv = rgb_to_hsv(image)
    mesh = hsv[..., 1] > 0.3
    assert mesh.sum() > 0.2 * mesh.size
    hue = hsv[..., 0][mesh]
    assert np.mean((hue < 0.03) | (hue > 0.97)) > 0.95


def test_comparison_sheet_grid(tmp_path):
    sphere = _sphere()
    box = trimesh.creation.box()
    frames = {n: sphere.vertices * (1 + 0.1 * n) for n in range(4)}
    boxes = {n: box.vertices + [0, 0.2 * n, 0] for n in (0, 2, 3)}  # frame 1 missing
    path = render.comparison_sheet(
        [0, 1, 3],
        {"source": frames, "other mesh": boxes, "as list": [frames[0], frames[1], frames[3]]},
        {"source": sphere.faces, "other mesh": box.faces, "as list": sphere.faces},
        tmp_path / "sheet.png",
        panel_size=(120, 100),
        title="sheet",
    )
    image = _png(path)
    top = 34 + 24  # title, column titles
    assert image.shape[0] == top + 3 * 100 + 8
    left = image.shape[1] - 3 * 120 - 8  # the row-label band
    assert 60 < left < 200
    blank = image[top + 100 : top + 200, left + 120 : left + 240]  # row 2, frame 1
    assert blank.min() > 0.99
    drawn = image[top + 100 : top + 200, left : left + 120]
    assert drawn.min() < 0.5


def test_error_heatmap_colours_follow_the_error(tmp_path):
    sphere = _sphere()
    V = sphere.vertices
    error = np.where(V[:, 0] > 0, 0.2, 0.0)  # +x half wrong, -x half right
    view = render.View(0, 0, "y")  # from +z: +x is on the right of the panel
    path = render.error_heatmap(V, sphere.faces, error, tmp_path / "h.png", view, (600, 300))
    image = _png(path)
    assert image.shape[:2] == (300, 600)
    panel = image[:, : (600 - 118) // 2]
    middle_row = panel[panel.shape[0] // 2]
    mesh = np.flatnonzero(middle_row.min(axis=1) < 0.97)
    low, high = middle_row[mesh[3]], middle_row[mesh[-4]]
    # YlOrRd: pale yellow (high blue channel) for 0, dark red (low green/blue) for the max.
    assert low[2] > high[2] + 0.2 and low[1] > high[1] + 0.2


def test_segmentation_picture_distinct_patch_colours(tmp_path):
    sphere = _sphere()
    centres = sphere.vertices[sphere.faces].mean(axis=1)
    labels = (centres[:, 0] > 0).astype(int) + 2 * (centres[:, 1] > 0)  # 4 quadrants
    path = render.segmentation_picture(
        sphere.vertices, sphere.faces, labels * 3 + 1, tmp_path / "s.png", size=(500, 280)
    )
    image = _png(path)
    assert image.shape[:2] == (280, 500)
    palette = render.patch_colors(4)
    hues = rgb_to_hsv(image)[..., 0][rgb_to_hsv(image)[..., 1] > 0.3]
    for colour in palette:  # every patch colour appears (up to shading)
        hue = rgb_to_hsv(colour)[0]
        distance = np.minimum(np.abs(hues - hue), 1 - np.abs(hues - hue))
        assert np.mean(distance < 0.02) > 0.03
    assert len({tuple(c) for c in render.patch_colors(40)}) == 40


def test_no_partial_picture_on_failure(tmp_path, monkeypatch):
    sphere = _sphere()

    def broken(*args, **kwargs):
        raise KeyboardInterrupt

    monkeypatch.setattr(layout, "shade", broken)  # the renderer the layout calls
    with pytest.raises(KeyboardInterrupt):
        render.render_meshes([("", sphere.vertices, sphere.faces, None)], tmp_path / "x.png")
    assert list(tmp_path.iterdir()) == []


def test_vertex_errors_agree_with_evaluate():
    rng = np.random.default_rng(1)
    truth = rng.normal(size=(50, 3))
    result = truth + 0.01 * rng.normal(size=(50, 3)) + [3.0, 0, 0]  # + a translation
    reference = rng.normal(size=(50, 3))
    errors = render.vertex_errors(result, truth, reference)
    mean, largest = truth_error(result, truth, reference)
    assert errors.mean() == pytest.approx(mean) and errors.max() == pytest.approx(largest)


# ------------------------------------------------------------------ nodes


def _animations() -> tuple[Mesh, Frames, Frames, Frames]:
    sphere = _sphere()
    V = sphere.vertices
    source = Frames({n: V * [1 + 0.1 * n, 1, 1] for n in range(1, 7)})
    result = Frames({n: V * [1, 1 + 0.1 * n, 1] for n in range(1, 7)})
    truth = Frames({n: V * [1, 1 + 0.12 * n, 1] for n in range(1, 7)})
    return sphere, source, result, truth


def test_comparison_nodes(tmp_path):
    sphere, source, result, truth = _animations()
    out = render.render_comparison(
        source, sphere, source, result, sphere, path=str(tmp_path / "c.png"), columns=3
    )
    assert out == {"files": [str(tmp_path / "c.png")]}
    assert _png(tmp_path / "c.png").shape[0] == 6 + 24 + 3 * 220 + 8
    out = render.render_comparison(
        source, sphere, source, result, sphere, truth, path=str(tmp_path / "t.png"), frames=[2, 6]
    )
    image = _png(Path(out["files"][0]))
    assert image.shape[0] == 6 + 24 + 4 * 220 + 8  # 4 rows of 220 px panels
    assert image.shape[1] > 2 * 220
    with pytest.raises(KeyError, match="frames \\[9\\]"):
        render.render_comparison(
            source, sphere, source, result, sphere, path=str(tmp_path / "x.png"), frames=[9]
        )
    spec = node_api.get("render.comparison")
    assert spec.sink and list(spec.inputs)[-1] == "truth"


def test_error_heatmap_node_shows_the_worst_frame(tmp_path, monkeypatch):
    sphere, _, result, truth = _animations()
    shown = {}
    original = render.error_heatmap

    def spy(V, F, error, path, view, **kwargs):
        shown.update(V=V, error=error, title=kwargs["title"])
        return original(V, F, error, path, view, **kwargs)

    module = importlib.import_module("ebdt.nodes.render.error_heatmap")  # (its function
    monkeypatch.setattr(module, "error_heatmap", spy)  # shadows it on the package)
    out = render.render_error_heatmap(result, truth, sphere, path=str(tmp_path / "e.png"))
    assert np.array_equal(shown["V"], result[6])  # the error grows with the frame number
    assert shown["title"].startswith("frame 6:")
    assert _png(Path(out["files"][0])).shape[:2] == (400, 760)
    render.render_error_heatmap(result, truth, sphere, path=str(tmp_path / "e2.png"), frame=2)
    assert np.array_equal(shown["V"], result[2])


def test_segmentation_node(tmp_path):
    sphere = _sphere()
    labels = (sphere.vertices[sphere.faces].mean(axis=1)[:, 2] > 0).astype(int)
    import networkx as nx

    segmentation = Segmentation(labels, nx.Graph([(0, 1)]))
    out = render.render_segmentation(sphere, segmentation, path=str(tmp_path / "s.png"), up="z")
    assert _non_uniform(_png(Path(out["files"][0])))
