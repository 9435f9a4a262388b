"""Benchmarks: thin commands that measure the library and write CSV + PNG (matplotlib lazily)."""
