"""Benchmarks behind ``clue-drake bench``. Each module has ``add_arguments(parser)``
and ``run(args) -> dict`` (the figures it prints as JSON)."""
