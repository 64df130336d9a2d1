"""The headless renderer: a small vectorized z-buffer rasterizer and its shading.

Orthographic camera (``View``), per-pixel barycentric interpolation of vertex normals, two
lights + ambient + a soft highlight, 2x2 supersampling, outlines at silhouettes, depth
jumps and patch boundaries. Pure numpy; matplotlib only maps data values to colours.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import TYPE_CHECKING, Literal

import numpy as np

from ebdt.nodes.geometry import face_normals

if TYPE_CHECKING:  # matplotlib is imported when a picture is drawn: fast CLI start
    from matplotlib.colors import Normalize

ERROR_UNITS = "vertex error (fraction of bbox diagonal)"
CLAY = (0.74, 0.74, 0.78)
BACKGROUND = (1.0, 1.0, 1.0)
DPI = 100
SUPERSAMPLE = 2
CANDIDATE_BUDGET = 4_000_000  # pixels tested per rasterizer chunk (bounds memory)

Up = Literal["y", "z"]


@dataclass(frozen=True)
class View:
    """An orthographic camera direction.

    Attributes
    ----------
    azimuth : degrees around the up axis; 0 looks at the front, i.e. from +z for y-up
        (the OBJ / glTF habit of characters facing +z), from +y for z-up
    elevation : degrees above the horizon
    up : the world axis that points up on screen, "y" (OBJ, glTF) or "z" (Blender,
        ebdt's synthetic creature)
    """

    azimuth: float = 35.0
    elevation: float = 15.0
    up: Up = "y"

    def basis(self) -> np.ndarray:
        """(3, 3) rows: screen right, screen up, toward the viewer (world units)."""
        if self.up not in ("y", "z"):
            raise ValueError(f"up must be 'y' or 'z', got {self.up!r}")
        up = np.array([0.0, 1.0, 0.0]) if self.up == "y" else np.array([0.0, 0.0, 1.0])
        front = np.array([0.0, 0.0, 1.0]) if self.up == "y" else np.array([0.0, 1.0, 0.0])
        right = np.cross(up, front)
        a, e = math.radians(self.azimuth), math.radians(self.elevation)
        toward = math.cos(e) * (math.cos(a) * front + math.sin(a) * right) + math.sin(e) * up
        screen_x = np.cross(up, toward)
        screen_x /= np.linalg.norm(screen_x)
        return np.stack([screen_x, np.cross(toward, screen_x), toward])

    def turned(self, degrees: float) -> View:
        """The same camera moved ``degrees`` further around the up axis."""
        return View(self.azimuth + degrees, self.elevation, self.up)


DEFAULT_VIEW = View()
"""The default camera: 35° around the up axis, 15° above the horizon, y up."""


# --------------------------------------------------------------------------- rasterizer


def rasterize(
    X: np.ndarray, depth: np.ndarray, F: np.ndarray, width: int, height: int
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Z-buffer rasterization of triangles.

    Parameters
    ----------
    X : (V, 2) float pixel coordinates (column, row); pixel (r, c) has its centre at
        (c + 0.5, r + 0.5), rows go down
    depth : (V,) float, larger = nearer the viewer
    F : (F, 3) int triangles
    width, height : image size in pixels

    Returns
    -------
    face : (height, width) int64, the visible face per pixel, -1 for background
    bary : (height, width, 3) float64 barycentric coordinates of the pixel centre in it
    z : (height, width) float64 depth of the visible surface (-inf for background)
    """
    T = X[F]  # (F, 3, 2)
    Z = depth[F]
    A, B, C = T[:, 0], T[:, 1], T[:, 2]
    area2 = (B[:, 0] - A[:, 0]) * (C[:, 1] - A[:, 1]) - (B[:, 1] - A[:, 1]) * (C[:, 0] - A[:, 0])
    lo, hi = T.min(axis=1), T.max(axis=1)
    c0 = np.maximum(np.ceil(lo[:, 0] - 0.5), 0).astype(np.int64)
    c1 = np.minimum(np.floor(hi[:, 0] - 0.5), width - 1).astype(np.int64)
    r0 = np.maximum(np.ceil(lo[:, 1] - 0.5), 0).astype(np.int64)
    r1 = np.minimum(np.floor(hi[:, 1] - 0.5), height - 1).astype(np.int64)
    w, h = c1 - c0 + 1, r1 - r0 + 1
    live = np.flatnonzero((w > 0) & (h > 0) & (np.abs(area2) > 1e-12))
    # Barycentric weights of B and C as affine functions of the pixel centre (px, py).
    inv = 1.0 / area2[live]
    coef_b = np.stack([(C[live, 1] - A[live, 1]) * inv, -(C[live, 0] - A[live, 0]) * inv], axis=1)
    coef_c = np.stack([-(B[live, 1] - A[live, 1]) * inv, (B[live, 0] - A[live, 0]) * inv], axis=1)
    counts = (w * h)[live]
    ends = np.cumsum(counts)
    chunk_starts = np.searchsorted(
        ends, np.arange(0, ends[-1] if len(ends) else 0, CANDIDATE_BUDGET)
    )
    bounds = np.unique(np.append(chunk_starts, len(live)))
    kept: list[tuple[np.ndarray, ...]] = []
    for first, last in zip(bounds[:-1], bounds[1:], strict=True):
        sel = np.arange(first, last)
        n = counts[sel]
        t = np.repeat(sel, n)  # index into live
        k = np.arange(n.sum()) - np.repeat(np.cumsum(n) - n, n)
        faces = live[t]
        col = c0[faces] + k % w[faces]
        row = r0[faces] + k // w[faces]
        px = col + 0.5 - A[faces, 0]
        py = row + 0.5 - A[faces, 1]
        wb = coef_b[t, 0] * px + coef_b[t, 1] * py
        wc = coef_c[t, 0] * px + coef_c[t, 1] * py
        wa = 1.0 - wb - wc
        inside = (wa >= -1e-9) & (wb >= -1e-9) & (wc >= -1e-9)
        faces, wa, wb, wc = faces[inside], wa[inside], wb[inside], wc[inside]
        z = wa * Z[faces, 0] + wb * Z[faces, 1] + wc * Z[faces, 2]
        kept.append((row[inside] * width + col[inside], z, faces, wb, wc))
    face = np.full(width * height, -1, np.int64)
    bary = np.zeros((width * height, 3))
    zbuf = np.full(width * height, -np.inf)
    if kept:
        pixel, z, faces, wb, wc = (np.concatenate(parts) for parts in zip(*kept, strict=True))
        order = np.lexsort((-z, pixel))  # by pixel, nearest first
        first = np.ones(len(order), bool)
        first[1:] = pixel[order][1:] != pixel[order][:-1]
        win = order[first]
        face[pixel[win]] = faces[win]
        bary[pixel[win]] = np.stack([1.0 - wb[win] - wc[win], wb[win], wc[win]], axis=1)
        zbuf[pixel[win]] = z[win]
    return face.reshape(height, width), bary.reshape(height, width, 3), zbuf.reshape(height, width)


def vertex_normals(V: np.ndarray, F: np.ndarray) -> np.ndarray:
    """Area-weighted unit vertex normals (V, 3); isolated vertices get (0, 0, 1)."""
    n = face_normals(V, F) * double_areas(V, F)[:, None]
    sums = np.zeros_like(V, dtype=np.float64)
    np.add.at(sums, F, n[:, None, :])
    length = np.linalg.norm(sums, axis=1, keepdims=True)
    return np.where(length > 0, sums / np.where(length > 0, length, 1), [0.0, 0.0, 1.0])


def double_areas(V: np.ndarray, F: np.ndarray) -> np.ndarray:
    return np.linalg.norm(np.cross(V[F[:, 1]] - V[F[:, 0]], V[F[:, 2]] - V[F[:, 0]]), axis=1)


def boundary_lines(labels: np.ndarray) -> np.ndarray:
    """(H, W) bool: pixels whose label differs from a right or lower neighbour's."""
    edge = np.zeros(labels.shape, bool)
    edge[:, :-1] |= labels[:, 1:] != labels[:, :-1]
    edge[:-1, :] |= labels[1:, :] != labels[:-1, :]
    return edge


def shade(
    V: np.ndarray,
    F: np.ndarray,
    *,
    width: int,
    height: int,
    view: View,
    scale: float,
    center: np.ndarray,
    face_colors: np.ndarray | None = None,
    vertex_values: np.ndarray | None = None,
    cmap: str = "viridis",
    norm: Normalize | None = None,
    patch_labels: np.ndarray | None = None,
) -> np.ndarray:
    """Render one mesh into an RGB image (antialiased by 2x2 supersampling).

    Parameters
    ----------
    V : (V, 3) vertex positions, F : (F, 3) triangles
    width, height : output size in pixels
    view : camera direction
    scale : pixels per world unit (the same for every panel of a picture)
    center : (2,) screen-plane point (in ``view.basis()`` x, y) at the image centre
    face_colors : (F, 3) RGB in [0, 1] per face; default a neutral clay
    vertex_values : (V,) scalars, interpolated per pixel and mapped by ``cmap``/``norm``
    patch_labels : (F,) int; boundaries between different labels are drawn as lines

    Returns
    -------
    (height, width, 3) float64 RGB in [0, 1] on a white background.
    """
    V = np.asarray(V, dtype=np.float64)
    F = np.asarray(F, dtype=np.int64)
    ss = SUPERSAMPLE
    W, H = width * ss, height * ss
    basis = view.basis()
    P = V @ basis.T  # (x right, y up, depth toward viewer)
    X = np.stack(
        [(P[:, 0] - center[0]) * scale * ss + W / 2, (center[1] - P[:, 1]) * scale * ss + H / 2],
        axis=1,
    )
    face, bary, z = rasterize(X, P[:, 2], F, W, H)
    hit = face >= 0
    f, b = face[hit], bary[hit]

    normals = vertex_normals(V, F) @ basis.T  # camera space
    n = np.einsum("pk,pkj->pj", b, normals[F[f]])
    n /= np.maximum(np.linalg.norm(n, axis=1, keepdims=True), 1e-12)
    n *= np.where(n[:, 2:3] < 0, -1.0, 1.0)  # two-sided: back faces seen through holes
    key_light, fill_light, highlight = _lights(n)
    diffuse = 0.25 + 0.62 * key_light + 0.22 * fill_light
    specular = 0.18 * highlight
    if vertex_values is not None:
        values = np.einsum("pk,pk->p", b, np.asarray(vertex_values, float)[F[f]])
        import matplotlib as mpl
        from matplotlib.colors import Normalize

        colormap = mpl.colormaps[cmap]
        base = colormap((norm or Normalize())(values))[:, :3]
        diffuse = 0.55 + 0.4 * key_light + 0.12 * fill_light  # flatter: data colours readable
        specular = specular * 0.5
    elif face_colors is not None:
        base = np.asarray(face_colors, float)[f, :3]
    else:
        base = np.broadcast_to(CLAY, (len(f), 3))
    image = np.empty((H, W, 3))
    image[:] = BACKGROUND
    image[hit] = np.clip(base * diffuse[:, None] + specular[:, None], 0, 1)
    _outline(image, face, z, float(np.ptp(P[:, 2])), patch_labels)
    return image.reshape(height, ss, width, ss, 3).mean(axis=(1, 3))


def _lights(n: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Key and fill light (Lambert) and a soft highlight of unit camera-space normals (N, 3)."""
    key = np.array([-0.45, 0.55, 0.70])
    key /= np.linalg.norm(key)
    fill = np.array([0.65, -0.10, 0.75])
    fill /= np.linalg.norm(fill)
    halfway = key + [0.0, 0.0, 1.0]
    halfway /= np.linalg.norm(halfway)
    highlight = np.clip(n @ halfway, 0, None) ** 36
    return np.clip(n @ key, 0, None), np.clip(n @ fill, 0, None), highlight


def _outline(
    image: np.ndarray,
    face: np.ndarray,
    z: np.ndarray,
    extent: float,
    patch_labels: np.ndarray | None,
) -> None:
    """Darken, in place, the silhouette and depth jumps (a limb in front of the body) and
    the borders between patches. ``face`` / ``z``: the rasterizer's buffers (H, W);
    ``extent``: the mesh's depth range (a jump is 4 % of it)."""
    hit = face >= 0
    extent = max(extent, 1e-12)
    zfill = np.where(hit, z, z[hit].min() - extent if hit.any() else 0)
    jump = np.zeros(hit.shape, bool)
    jump[:, :-1] |= np.abs(np.diff(zfill, axis=1)) > 0.04 * extent
    jump[:-1, :] |= np.abs(np.diff(zfill, axis=0)) > 0.04 * extent
    image[jump | boundary_lines(hit)] *= 0.35
    if patch_labels is not None:
        labels = np.where(hit, np.asarray(patch_labels)[np.maximum(face, 0)], -1)
        image[boundary_lines(labels) & hit] *= 0.25
