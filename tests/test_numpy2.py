"""numpy 2 semantics where they differ from numpy 1: a numpy scalar's repr
(``np.float64(nan)``, not ``nan``) must not leak into what ebdt stores or prints.
(Number parsing, where ``np.fromstring`` now raises, is tested in test_numbers.py.)"""

from __future__ import annotations

import math

import numpy as np
import pytest

from ebdt.runner import codec


@pytest.mark.parametrize("number", [math.nan, math.inf, -math.inf, 0.5])
@pytest.mark.parametrize("kind", [np.float64, np.float32, float])
def test_a_cached_float_comes_back_whatever_its_type(number, kind):
    value = {"overall": kind(number), "frames": [kind(number)]}
    back = codec.loads(codec.dumps(value))
    for got in (back["overall"], back["frames"][0]):
        assert type(got) is float
        assert got == float(kind(number)) or (math.isnan(got) and math.isnan(number))
