"""Benchmarks: each prints its time as a ratio against a baseline measured in the same run,
together with its error. Run them with ``bakery bench NAME``."""
