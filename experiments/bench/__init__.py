"""Benchmarks: each module prints and saves JSON (and PNG) results; see docs/benchmarks.md."""
