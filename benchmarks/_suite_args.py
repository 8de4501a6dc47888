"""The command-line options the stationary-fit benchmarks share (imported by the scripts beside it)."""

from __future__ import annotations

import argparse

#: The photo suites with ground truth the scripts run on.
SUITES = ["procedural", "supertuxkart", "glmark2", "cube2"]


def suite_parser(doc: str | None) -> argparse.ArgumentParser:
    """A parser with ``--suite``, ``--seed``, ``--size`` (256) and ``--threads`` (1); a script adds its own."""
    ap = argparse.ArgumentParser(description=doc, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--suite", default="procedural", choices=SUITES)
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--size", type=int, default=256)
    ap.add_argument("--threads", type=int, default=1)
    return ap
