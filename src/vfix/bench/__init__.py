"""Benchmarks of the control-loop building blocks (run through ``vfix bench ...``)."""

from __future__ import annotations

from vfix.bench.distance_bench import run_distance_bench

__all__ = ["run_distance_bench"]
