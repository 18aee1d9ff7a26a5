"""The range coder's context classes, compiled (numba): ``entropy._iv_class`` & co. for jitted code.

For: ``entropy_fast`` (the compiled coder) and the rate chooser in ``tracks`` (the code lengths it minimises),
one definition for both. Kept apart from ``entropy_fast`` so that importing ``tracks`` does not load the
compiled coder (its explicit signature makes numba load it at import: about 0.24 s); the plain twins in
``entropy.py`` are the definition, and ``tests/test_entropy_fast.py`` holds the coders built on them equal.
Never does I/O; never change a class without a new record kind (they are part of the format).
"""

from __future__ import annotations

from numba import njit


@njit(cache=True)
def _iv_class(s):
    return 0 if s <= 1 else 1 if s <= 3 else 2 if s <= 6 else 3 if s <= 11 else 4


@njit(cache=True)
def _dv_class(m):
    return 0 if m <= 0 else 1 if m == 1 else 2 if m <= 3 else 3


@njit(cache=True)
def _t_class(t):
    return t - 1 if t <= 4 else 4 if t <= 6 else 5 if t <= 9 else 6


@njit(cache=True)
def _prev_class(s):
    return 0 if s == 0 else 1 if s <= 3 else 2 if s <= 7 else 3


@njit(cache=True)
def _left_class(r):
    return 0 if r <= 2 else 1 if r <= 4 else 2 if r <= 8 else 3 if r <= 16 else 4 if r <= 32 else 5
