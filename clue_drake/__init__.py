"""clue_drake: CLUE zero-shot object-goal navigation as Drake LeafSystems.

Layers: ``core`` holds pure numpy/scipy/opencv algorithms (no pydrake), ``systems``
adapts them to Drake ports and state; ``world``, ``perception``, ``knowledge`` and
``sim`` provide the houses, the sensing, the offline commonsense and the closed loop.
"""

__version__ = "0.1.0"
