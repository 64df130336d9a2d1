"""Decimal text to float64 at C speed, the same on numpy 1 and 2.

``np.fromstring(text, sep=" ")`` parses whitespace-separated numbers with C ``strtod``
(correctly rounded). At a word that is no number, numpy 1 stops and warns
(``DeprecationWarning``), while numpy 2 raises ``ValueError``. ``parse_floats`` gives
one answer on both: the numbers, or ``None``; ``first_bad_word`` then finds the word at
fault, for the reader's message naming its line.
"""

from __future__ import annotations

import warnings

import numpy as np


def parse_floats(text: bytes) -> np.ndarray | None:
    """(n,) float64 of the whitespace-separated words of ``text``, or ``None`` when a
    word is no number (``first_bad_word`` finds it). The caller, who has counted the
    words, checks that there are ``n``."""
    with warnings.catch_warnings():
        warnings.simplefilter("error", DeprecationWarning)  # numpy 1: a stop is an error
        try:
            values = np.fromstring(text, sep=" ")
        except (ValueError, DeprecationWarning):
            return None
    return values


def is_number(word: bytes) -> bool:
    """Whether ``word`` (no whitespace) is a decimal number as ``strtod`` reads one:
    Python's ``float`` grammar less its digit separators (``1_0``)."""
    if b"_" in word:
        return False
    try:
        float(word)
    except ValueError:
        return False
    return True


def first_bad_word(text: bytes) -> int | None:
    """Index of the first whitespace-separated word of ``text`` that is no number, or
    ``None`` when all are."""
    for k, word in enumerate(text.split()):
        if not is_number(word):
            return k
    return None
