"""What a label-image value means.

The scene gives every visual geometry a ``RenderLabel``: one per object instance, one
per room's floor and one per room's walls, so a pixel tells which instance, category
and room it shows. :class:`LabelLookup` maps a label value back to that.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np


@dataclass(frozen=True)
class LabelInfo:
    label: int
    kind: str  # "object", "floor", "wall", "ceiling" or "robot"
    category: str  # object category; "floor"/"wall"/"robot" for the others
    room_id: str  # "" where no room applies (the robot, exterior walls)
    room_type: str
    instance_id: str = ""  # the house object's id for kind "object"


class LabelLookup:
    """label value -> :class:`LabelInfo`. Values not in the table (Drake's reserved
    kEmpty/kDontCare, sky) look up as None."""

    def __init__(self, infos: list[LabelInfo]):
        self._by_label = {i.label: i for i in infos}
        if len(self._by_label) != len(infos):
            raise ValueError("LabelLookup: duplicate label values")

    def __getitem__(self, label: int) -> LabelInfo:
        return self._by_label[int(label)]

    def get(self, label: int) -> LabelInfo | None:
        return self._by_label.get(int(label))

    def __iter__(self):
        return iter(self._by_label.values())

    def __len__(self):
        return len(self._by_label)

    def labels_where(self, **match) -> np.ndarray:
        """Label values whose info fields equal ``match`` (e.g. ``category="tv"``)."""
        return np.array([i.label for i in self._by_label.values()
                         if all(getattr(i, k) == v for k, v in match.items())], dtype=np.int32)
