"""Command line shared by the benchmarks: ``--help`` prints the script's docstring, unknown options fail.

Each ``bench_*.py`` hands its module docstring (which says what it measures and how to run it) and,
where it takes options, a function adding them to the parser.
"""

from __future__ import annotations

import argparse
from collections.abc import Callable, Sequence


def parse_args(doc: str | None, argv: Sequence[str] | None = None,
               options: Callable[[argparse.ArgumentParser], None] | None = None) -> argparse.Namespace:
    """``argv`` (default ``sys.argv[1:]``) parsed against the script's ``options``; ``--help`` shows
    ``doc`` and the options and exits 0, an unknown option or a bad value exits 2 naming it."""
    parser = argparse.ArgumentParser(description=doc, formatter_class=argparse.RawDescriptionHelpFormatter)
    if options is not None:
        options(parser)
    return parser.parse_args(argv)
