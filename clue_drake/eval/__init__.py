"""Habitat-style ObjectNav evaluation: episodes, metrics, benchmark runs, reports."""
