"""The benchmarks' command lines: ``--help`` prints the benchmark's own docstring.

Each benchmark is run as a script (``python benchmarks/bench_x.py``, as docs/benchmarks.md
says), so this folder is on its path and ``from _cli import parser`` finds this module."""

from __future__ import annotations

import argparse


def parser(doc: str | None) -> argparse.ArgumentParser:
    """An argument parser whose description is ``doc`` (a benchmark's module docstring), laid
    out as written."""
    return argparse.ArgumentParser(
        description=doc, formatter_class=argparse.RawDescriptionHelpFormatter
    )
