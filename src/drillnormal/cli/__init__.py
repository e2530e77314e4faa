"""Command-line entry point: ``drillnormal <command> ...``.

Each command group lives in its own module exposing ``register(subparsers)``; this is
the only package that prints or exits.
"""

from .main import main

__all__ = ["main"]
