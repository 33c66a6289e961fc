"""Work arrays kept between calls (issue 15): a stream of same-size frames then
allocates its image-size temporaries once, instead of once per frame. Each array of
more than glibc's mmap threshold that numpy frees is given back to the system and the
next one is page-faulted in again, which made a frame's temporaries cost more in the
loop than their arithmetic."""

import numpy as np


class Scratch:
    """Named arrays, made on first use and remade when the shape or dtype asked for
    changes. Their contents are whatever the last user left: every user writes an
    array whole before reading it. One owner (a system, called from one thread)."""

    def __init__(self):
        self._arrays: dict[str, np.ndarray] = {}

    def get(self, name: str, shape: tuple[int, ...], dtype) -> np.ndarray:
        """The array called ``name``, of ``shape`` and ``dtype`` (contents undefined)."""
        a = self._arrays.get(name)
        if a is None or a.shape != tuple(shape) or a.dtype != np.dtype(dtype):
            a = self._arrays[name] = np.empty(shape, dtype)
        return a
