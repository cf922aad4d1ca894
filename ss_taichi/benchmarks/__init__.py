"""Benchmark implementations for ``python -m ss_taichi.bench``."""
