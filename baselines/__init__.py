"""Contestants: reference classifiers that use only the public API of :mod:`bimanual_bench`."""
