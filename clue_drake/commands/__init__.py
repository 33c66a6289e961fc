"""Sub-commands of ``clue-drake``: each module defines ``register(subparsers)`` and
sets ``func`` on its parsers."""
