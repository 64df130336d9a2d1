"""Picture: a character with two eyes and a planted foot, through ebdt's own transfer.

The scene is ``ebdt.nodes.synthetic.pieces.pieced_creature`` (the built-in creature with an
icosphere on top of its head, carried by the head bone) with that sphere split into
two eyes: each a copy of it moved sideways by ``EYE_GAP`` of its radius, carried by the
same head motion (recovered per frame by a rigid fit of the sphere), so each eye is its
own connected component on both characters and its truth is known. The animation is
re-rooted as in ``bench/contacts.py``: per frame, minus the motion of the rest pose's
lowest vertex (a foot) during a span, so that foot vertex is still over the span by
construction.

Rows (frames across the span), through ``ebdt.blender.run.transfer_frames`` (the graph
``ebdt transfer`` runs, plain deformation transfer):

- ``source``;
- ``--set contacts.node=contacts.none --set transfer.params.pieces=source``: no planted
  contacts, and the eyes following their source pieces' own displacement (the way
  measured worse in ``bench/pieces.py``);
- the default: eyes ride on the head they sit on, contacts on.

The foot patch is drawn red, the eyes dark. It prints, per row, the foot vertex's largest
distance from its first position over the span and the eyes' worst centroid error against
their truth (after removing the body's mean offset), both % of the target's bounding-box
diagonal, and writes ``docs/real-character.png``.

    python bench/character_picture.py
    python bench/character_picture.py --out /tmp/character.png
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

import numpy as np
from contacts import drift, foot, reroot  # bench/contacts.py, beside this script
from scipy.spatial.transform import Rotation

from ebdt.blender.run import transfer_frames
from ebdt.nodes.render.layout import Panel, grid
from ebdt.nodes.render.raster import CLAY, View
from ebdt.nodes.synthetic.pieces import pieced_creature
from ebdt.nodes.types import Mesh

EYE_GAP = 1.25
"""Each eye's sideways offset from the sphere's centre, in sphere radii."""
FOOT_PATCH = 0.05
"""Target faces within this fraction of the diagonal of the foot vertex are drawn red."""
PAD = 0.03
"""Half the side of the ground square under the foot's planted position, of the diagonal."""
FRAMES = 24
"""Frames of the animation; the planted span is ``(FRAMES // 5, FRAMES // 5 + FRAMES // 2)``."""
RED, EYE, PAD_COLOR = (0.85, 0.15, 0.12), (0.15, 0.18, 0.32), (0.98, 0.75, 0.35)
AZIMUTH = 65.0
"""Camera degrees around the up axis: the foot's drift (mostly along the creature's
facing, +y) shows across the picture, and both eyes stay in sight."""
ROWS = {
    "contacts off, eyes from source": [
        "contacts.node=contacts.none",
        "transfer.params.pieces=source",
    ],
    "default: eyes ride, contacts on": [],
}
"""Target rows: label -> ``--set`` overrides of the dt graph."""


def two_eyes(
    rest: np.ndarray, posed: np.ndarray, piece: np.ndarray, faces: np.ndarray, count: int
) -> tuple[np.ndarray, np.ndarray, np.ndarray, list[np.ndarray]]:
    """The piece split into two eyes moved sideways (x) by ``EYE_GAP`` radii.

    Parameters
    ----------
    rest : (V, 3) rest vertices, the piece's at ``piece``; posed : (n, V, 3)
    faces : (F, 3) with the piece's faces last (``pieced_creature``'s order)
    count : the first vertex of the piece (the body's vertex count)

    Returns
    -------
    rest (V + P, 3), posed (n, V + P, 3), faces (F + P_f, 3) and the two eyes' vertex
    indices. The second eye is the piece's copy appended; both move with the rigid
    motion that carries the piece at each frame (a least-squares fit).
    """
    P = rest[piece]
    centre = P.mean(axis=0)
    shift = np.array([EYE_GAP * np.linalg.norm(P - centre, axis=1).max(), 0.0, 0.0])
    out_rest = np.vstack([rest, P + shift])
    out_rest[piece] -= shift
    out_posed = np.empty((len(posed), len(out_rest), 3))
    for i, X in enumerate(posed):
        Q = X[piece]
        turn = Rotation.align_vectors(Q - Q.mean(axis=0), P - centre)[0]
        moved = turn.apply(shift)
        out_posed[i] = np.vstack([X, Q + moved])
        out_posed[i, piece] -= moved
    piece_faces = faces[np.isin(faces[:, 0], piece)]
    second = np.arange(len(rest), len(out_rest))
    out_faces = np.vstack([faces, piece_faces - count + len(rest)])
    return out_rest, out_posed, out_faces, [piece, second]


def eye_error(result: dict, truth: dict, body: np.ndarray, eyes: list[np.ndarray]) -> float:
    """Worst eye centroid error over the frames, after removing the body's mean offset
    from the truth (world units)."""
    worst = 0.0
    for n, X in result.items():
        T = truth[n]
        X = X + (T[body] - X[body]).mean(axis=0)
        for eye in eyes:
            worst = max(worst, float(np.linalg.norm(X[eye].mean(0) - T[eye].mean(0))))
    return worst


def with_pad(
    V: np.ndarray, F: np.ndarray, colors: np.ndarray, at: np.ndarray, half: float
) -> Panel:
    """A panel of the mesh plus a ground square (two triangles, ``PAD_COLOR``) of half
    side ``half`` centred just under the point ``at`` (3,): where the foot was planted."""
    corners = at + np.array([[-1, -1, 0], [1, -1, 0], [1, 1, 0], [-1, 1, 0]]) * half
    corners[:, 2] -= 0.002 * half
    square = np.array([[0, 1, 2], [0, 2, 3]]) + len(V)
    return Panel(
        np.vstack([V, corners]),
        np.vstack([F, square]),
        face_colors=np.vstack([colors, [PAD_COLOR, PAD_COLOR]]),
    )


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument(
        "--out", default=str(Path(__file__).parents[1] / "docs" / "real-character.png")
    )
    args = parser.parse_args(argv)
    c = pieced_creature(seed=0, frames=FRAMES)
    count = len(c.body)
    src_V, src_posed, faces, eyes = two_eyes(
        c.source_ref.vertices, c.source, c.piece, c.source_ref.faces, count
    )
    tgt_V, tgt_truth, _, _ = two_eyes(c.target.vertices, c.truth, c.piece, c.target.faces, count)
    source_ref, target = Mesh(src_V, faces, "source"), Mesh(tgt_V, faces, "target")
    vertex = foot(source_ref)
    span = (FRAMES // 5, FRAMES // 5 + FRAMES // 2)
    source = reroot(dict(enumerate(src_posed)), vertex, span)
    truth = reroot(dict(enumerate(tgt_truth)), vertex, span)
    diagonal = float(np.linalg.norm(np.ptp(tgt_V, axis=0)))
    rows: dict[str, dict[int, np.ndarray]] = {"source": source}
    labels = ["source"]
    print(f"{'row':<34} {'foot drift %':>13} {'eye error %':>12}")
    for label, settings in ROWS.items():
        out = transfer_frames(source_ref, source, target, backend="sequential", settings=settings)
        moved = 100 * drift(out, vertex, span) / diagonal
        error = 100 * eye_error(out, truth, c.body, eyes) / diagonal
        print(f"{label:<34} {moved:>13.3f} {error:>12.3f}")
        rows[label] = out
        labels.append(f"{label}: foot drifts {moved:.3f} %, eyes off {error:.3f} %")
    colors = np.tile(CLAY, (len(faces), 1))
    near = np.linalg.norm(tgt_V - tgt_V[vertex], axis=1) < FOOT_PATCH * diagonal
    colors[near[faces].all(axis=1)] = RED
    colors[np.isin(faces[:, 0], np.concatenate(eyes))] = EYE
    shown = list(np.linspace(*span, 4).round().astype(int))
    panels = []
    for label, frames in rows.items():
        half = PAD * float(np.linalg.norm(np.ptp(frames[span[0]], axis=0)))
        for n in shown:
            panel = with_pad(frames[n], faces, colors, frames[span[0]][vertex], half)
            panel.group = label
            panels.append(panel)
    Path(args.out).parent.mkdir(parents=True, exist_ok=True)
    written = grid(
        panels,
        len(shown),
        args.out,
        view=View(azimuth=AZIMUTH, elevation=20.0, up="z"),
        panel_size=(230, 230),
        row_labels=labels,
        column_titles=[f"frame {n}" for n in shown],
        title=f"foot (red) planted over frames {span[0]}-{span[1]} on its square; two eyes (dark)",
    )
    print(f"wrote {written}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
