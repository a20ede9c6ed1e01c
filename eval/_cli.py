"""Moved to dg_env.cli (kept while eval/bench_env.py is being written)."""

from dg_env.cli import parse_args

__all__ = ["parse_args"]
