"""The command line: parses, calls the library, prints. Errors on stderr, machine output on stdout.

Exit codes: 0 success, 1 a run failed (its reason is printed), 2 invalid input (nothing ran). One module
per command group; main.py holds the parser and the entry point."""
from .main import build_parser, main

__all__ = ["build_parser", "main"]
