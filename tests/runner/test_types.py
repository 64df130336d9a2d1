"""Port types: ``Frame[T]`` is ``Annotated[T, PER_FRAME]`` (a checker sees a T) and port
names are ``Annotated`` markers; the runner still finds both at run time."""

from __future__ import annotations

import pickle
from typing import Annotated, TypeAlias

import numpy as np

from ebdt.runner.node import get, node, scoped_registry
from ebdt.runner.types import (
    PER_FRAME,
    Frame,
    Frames,
    PortName,
    compatible,
    per_frame_element,
    port_type,
    type_name,
)

Points: TypeAlias = Annotated[np.ndarray, PortName("Points", "(N, 3) positions")]


def test_frame_is_annotated_and_its_element_comes_back():
    assert Frame[Points] == Annotated[np.ndarray, PortName("Points"), PER_FRAME]
    assert per_frame_element(Frame[Points]) == Points
    assert per_frame_element(Frame[int]) is int
    assert per_frame_element(Points) is None
    assert per_frame_element(Frames[Points]) is None
    assert per_frame_element(int) is None


def test_type_names_and_compatibility():
    assert type_name(Points) == "Points"
    assert type_name(Frame[Points]) == "Frame[Points]"
    assert type_name(Frames[Points]) == "Frames[Points]"
    assert type_name(Frame[int]) == "Frame[int]"
    # a port type made at run time is the same port type
    assert compatible(Frames[port_type("Points", np.ndarray)], Frames[Points])


def test_a_frame_input_becomes_a_mapped_frames_port():
    with scoped_registry():

        @node("toy.shift")
        def shift(points: Frame[Points], *, frame: int) -> Points:
            """Shift by the frame number."""
            return points + frame

        spec = get("toy.shift")
    port = spec.inputs["points"]
    assert port.mapped
    assert type_name(port.type) == "Frames[Points]"
    assert type_name(spec.outputs["out"].type) == "Frames[Points]"


def test_the_marker_survives_pickling():
    assert pickle.loads(pickle.dumps(PER_FRAME)) is PER_FRAME
    assert per_frame_element(pickle.loads(pickle.dumps(Frame[Points]))) == Points
