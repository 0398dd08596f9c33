"""Offline evaluation: the timeline of a replayed session, its scoring against ground truth, the report, and the
readers of the real public datasets that the tests and benchmarks use (``datasets``)."""
