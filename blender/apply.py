"""Results back onto the target: shape keys with keyframed values, or a Mesh Cache (PC2).

Neither replaces the target's mesh data: its UVs, materials, vertex groups and modifiers
stay. Shape keys act before every modifier; the Mesh Cache modifier is put first in the
stack for the same reason. Both show the same frame at every scene frame: a transferred
frame's result on its frame and, with a frame step, on the frames up to the next one;
outside the transferred frames the first / last frame's result.
"""

from __future__ import annotations

import re
from collections.abc import Mapping
from pathlib import Path
from typing import Any

import bpy
import numpy as np

from ebdt.nodes.io import write_pc2

RESULT_PREFIX = "ebdt_"
"""Result shape keys are named ``RESULT_PREFIX + frame`` (``ebdt_012``)."""
MODIFIER_NAME = "ebdt Mesh Cache"
"""The name of the Mesh Cache modifier the results are read through."""


class BlenderOutputError(ValueError):
    """Results that do not fit the target (vertex count, frame spacing)."""


def result_key_name(number: int, prefix: str = RESULT_PREFIX) -> str:
    """The shape key name of frame ``number``: ``prefix`` and the number, 3 digits or more."""
    return f"{prefix}{number:03d}" if number >= 0 else f"{prefix}-{-number:03d}"


def _result_pattern(prefix: str) -> re.Pattern[str]:
    return re.compile(re.escape(prefix) + r"-?\d+")


def _fcurves(key: Any) -> Any:
    """The F-curve collection animating a shape key datablock, or None.

    Blender >= 4.4 keeps F-curves in the channelbag of the action slot the datablock uses
    (``action.fcurves`` is gone in 5.0); before, on the action itself.
    """
    animation = key.animation_data
    if animation is None or animation.action is None:
        return None
    action = animation.action
    slot = getattr(animation, "action_slot", None)
    if slot is not None:
        from bpy_extras.anim_utils import action_get_channelbag_for_slot

        channelbag = action_get_channelbag_for_slot(action, slot)
        return None if channelbag is None else channelbag.fcurves
    return action.fcurves  # Blender < 4.4


def _fcurve(key: Any, data_path: str) -> Any:
    """A new, empty F-curve for ``data_path`` of the shape key datablock ``key``."""
    animation = key.animation_data or key.animation_data_create()
    if animation.action is None:
        animation.action = bpy.data.actions.new(f"{key.user.name} ebdt")
    action = animation.action
    if hasattr(action, "fcurve_ensure_for_datablock"):  # Blender >= 4.4: slotted actions
        fcurve = action.fcurve_ensure_for_datablock(key, data_path)
    else:
        fcurve = action.fcurves.find(data_path) or action.fcurves.new(data_path)
    fcurve.keyframe_points.clear()
    return fcurve


def clear_results(obj: Any, prefix: str = RESULT_PREFIX) -> int:
    """Remove a previous transfer's results from a mesh object.

    Removes the shape keys named ``prefix + frame number`` (and their F-curves) and the
    modifier named ``MODIFIER_NAME``; other shape keys and modifiers are kept.

    Returns
    -------
    The number of shape keys and modifiers removed.
    """
    removed = 0
    modifier = obj.modifiers.get(MODIFIER_NAME)
    if modifier is not None:
        obj.modifiers.remove(modifier)
        removed += 1
    keys = obj.data.shape_keys
    if keys is None:
        return removed
    pattern = _result_pattern(prefix)
    names = [b.name for b in keys.key_blocks if pattern.fullmatch(b.name)]
    fcurves = _fcurves(keys)
    if fcurves is not None:
        paths = {f'key_blocks["{name}"].value' for name in names}
        for fcurve in [f for f in fcurves if f.data_path in paths]:
            fcurves.remove(fcurve)
    for name in names:
        obj.shape_key_remove(keys.key_blocks[name])
        removed += 1
    return removed


def _check_frames(obj: Any, frames: Mapping[int, np.ndarray]) -> list[int]:
    """The frame numbers, ascending, once every frame is checked to fit ``obj``."""
    if not frames:
        raise BlenderOutputError("no frames to apply")
    count = len(obj.data.vertices)
    for number, V in frames.items():
        if np.shape(V) != (count, 3):
            raise BlenderOutputError(
                f"frame {number} has {np.shape(V)} vertices, but the target {obj.name!r} "
                f"has ({count}, 3)"
            )
    return sorted(frames)


def apply_shape_keys(
    obj: Any, frames: Mapping[int, np.ndarray], prefix: str = RESULT_PREFIX
) -> list[str]:
    """Add one shape key per frame to a mesh object and keyframe their values.

    Key ``prefix + N`` holds frame N's positions; its value is 1 on frame N and 0 on the
    neighbouring transferred frames, with CONSTANT interpolation, so that exactly one key
    is on at every transferred frame (and on the frames between, with a frame step). A
    Basis key is added first if the object has no shape keys. Previous results of the same
    prefix should be removed first (``clear_results``).

    Parameters
    ----------
    obj : the target mesh object (its mesh data is kept; keys are added)
    frames : frame number -> (V, 3) float positions in the object's local coordinates
        (stored as float32, as Blender does)
    prefix : the name prefix of the result keys

    Returns
    -------
    The names of the added keys, in frame order.
    """
    numbers = _check_frames(obj, frames)
    if obj.data.shape_keys is None:
        obj.shape_key_add(name="Basis", from_mix=False)
    names = []
    for number in numbers:
        block = obj.shape_key_add(name=result_key_name(number, prefix), from_mix=False)
        block.data.foreach_set("co", np.asarray(frames[number], dtype=np.float32).ravel())
        block.value = 0.0
        names.append(block.name)
    key = obj.data.shape_keys
    for index, name in enumerate(names):
        points = [(numbers[index], 1.0)]
        if index > 0:
            points.insert(0, (numbers[index - 1], 0.0))
        if index + 1 < len(numbers):
            points.append((numbers[index + 1], 0.0))
        fcurve = _fcurve(key, f'key_blocks["{name}"].value')
        fcurve.keyframe_points.add(len(points))
        fcurve.keyframe_points.foreach_set("co", [c for point in points for c in point])
        for point in fcurve.keyframe_points:
            point.interpolation = "CONSTANT"
        fcurve.update()
    obj.data.update()
    return names


def pc2_file(path: str | Path) -> Path:
    """The absolute file of a PC2 ``path`` (``//``: relative to the .blend file).

    Raises
    ------
    BlenderOutputError
        ``path`` is relative to the .blend file, which is not saved yet.
    """
    if str(path).startswith("//") and not bpy.data.filepath:
        raise BlenderOutputError(
            f"the PC2 file {path} is relative to the .blend file, which is not saved yet: "
            "save it first, or give an absolute path"
        )
    return Path(bpy.path.abspath(str(path)))


def apply_mesh_cache(obj: Any, frames: Mapping[int, np.ndarray], path: str | Path) -> Any:
    """Write the frames as a PC2 point cache and read them through a Mesh Cache modifier.

    The modifier (``MODIFIER_NAME``, OVERWRITE, no interpolation, scene time) goes first
    in the stack, where shape keys act, so the target's own modifiers act on top of it.

    Parameters
    ----------
    obj : the target mesh object (its mesh data is kept; a modifier is added)
    frames : frame number -> (V, 3) float positions in the object's local coordinates;
        the numbers must be evenly spaced (PC2 stores a start and a step)
    path : the PC2 file to write (a ``//`` path is relative to the .blend file, which must
        then be saved); the modifier keeps the path as given

    Returns
    -------
    The ``bpy.types.MeshCacheModifier``.
    """
    numbers = _check_frames(obj, frames)
    step = numbers[1] - numbers[0] if len(numbers) > 1 else 1
    if any(b - a != step for a, b in zip(numbers, numbers[1:], strict=False)):
        raise BlenderOutputError(
            f"a Mesh Cache needs evenly spaced frames, got {numbers}: use shape keys"
        )
    file = pc2_file(path)
    file.parent.mkdir(parents=True, exist_ok=True)
    write_pc2(file, {n: frames[n] for n in numbers})
    modifier = obj.modifiers.new(MODIFIER_NAME, "MESH_CACHE")
    modifier.cache_format = "PC2"
    modifier.filepath = str(path)
    modifier.deform_mode = "OVERWRITE"
    modifier.interpolation = "NONE"
    modifier.play_mode = "SCENE"
    modifier.time_mode = "FRAME"
    # The sample shown is round(frame_scale * frame - frame_start) (Blender's
    # MOD_meshcache, no interpolation). Sample k is frame f0 + k * step; the offset
    # 0.5 - 0.5 / step (0 for step 1) rounds the frames between two samples down to the
    # earlier one, as the shape keys hold it.
    modifier.frame_scale = 1.0 / step
    modifier.frame_start = numbers[0] / step + 0.5 - 0.5 / step
    obj.modifiers.move(len(obj.modifiers) - 1, 0)
    return modifier


__all__ = [
    "MODIFIER_NAME",
    "RESULT_PREFIX",
    "BlenderOutputError",
    "apply_mesh_cache",
    "apply_shape_keys",
    "clear_results",
    "pc2_file",
    "result_key_name",
]
