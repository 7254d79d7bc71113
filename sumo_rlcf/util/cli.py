"""What every command line of the package shares: one-line errors, checked numbers, the interrupt line.

Bad input is one line on stderr, ``error: ...``, and exit status 2, before anything runs; an interrupt
(Ctrl-C) is one line saying what was interrupted and what was kept, and exit status 130. Standard library
only: this module sits below the rest of the package.
"""

from __future__ import annotations

import argparse
import functools
import math
import re
import sys
from collections.abc import Callable
from pathlib import Path

EXIT_BAD_INPUT = 2
EXIT_INTERRUPTED = 130
"""128 + SIGINT, as a shell reports a command ended by Ctrl-C."""


class BadArguments(SystemExit):
    """What :class:`Parser` raises after printing its error line; :func:`entry` turns it into the return value."""


class Parser(argparse.ArgumentParser):
    """``argparse.ArgumentParser`` whose errors are one line, ``error: ... (see PROG --help)``, exit status 2
    (argparse's own print the usage block first)."""

    def error(self, message: str):
        print(f"error: {message} (see {self.prog} --help)", file=sys.stderr, flush=True)
        raise BadArguments(EXIT_BAD_INPUT)


def entry(main: Callable[..., int]) -> Callable[..., int]:
    """Decorate a command's ``main(argv)``: bad arguments return 2 like any other bad input, whether it runs as a
    program or is called (``--help`` still exits); a Ctrl-C the command does not report itself (before its work
    started, say) is the one interrupt line too: outputs are written only when complete, so nothing was."""

    @functools.wraps(main)
    def wrapped(*args, **kwargs) -> int:
        try:
            return main(*args, **kwargs)
        except BadArguments as exc:
            return int(exc.code)
        except KeyboardInterrupt:
            return interrupted(_prog(main), "nothing written (earlier outputs are as they were)")

    return wrapped


def _prog(main: Callable) -> str:
    mod = main.__module__
    if mod == "__main__":  # run as python -m PACKAGE.MODULE
        spec = getattr(sys.modules.get("__main__"), "__spec__", None)
        mod = spec.name if spec is not None else mod
    return "python -m " + mod.removesuffix(".__main__")


def _bounds_text(gt, ge, le, lt) -> str:
    num = lambda x: str(x) if isinstance(x, int) else f"{x:g}"  # noqa: E731
    if ge is not None and le is not None:
        return f"from {num(ge)} to {num(le)}"
    parts = []
    if gt is not None:
        parts.append(f"> {num(gt)}")
    if ge is not None:
        parts.append(f">= {num(ge)}")
    if lt is not None:
        parts.append(f"< {num(lt)}")
    if le is not None:
        parts.append(f"<= {num(le)}")
    return " and ".join(parts)


def number(*, gt: float | None = None, ge: float | None = None, le: float | None = None, lt: float | None = None,
           what: str = "a number") -> Callable[[str], float]:
    """An argparse ``type``: a finite float within the bounds given (NaN and inf are refused)."""
    bounds = _bounds_text(gt, ge, le, lt)
    want = f"{what} {bounds}" if bounds else what

    def parse(text: str) -> float:
        try:
            x = float(text)
        except ValueError:
            raise argparse.ArgumentTypeError(f"expected {want}, got {text!r}") from None
        ok = math.isfinite(x)
        ok = ok and (gt is None or x > gt) and (ge is None or x >= ge) and (le is None or x <= le)
        if not (ok and (lt is None or x < lt)):
            raise argparse.ArgumentTypeError(f"expected {want}, got {text!r}")
        return x

    parse.__name__ = "number"
    return parse


def integer(*, ge: int | None = None, le: int | None = None, what: str = "an integer") -> Callable[[str], int]:
    """An argparse ``type``: an integer within ``[ge, le]``."""
    bounds = _bounds_text(None, ge, le, None)
    want = f"{what} {bounds}" if bounds else what

    def parse(text: str) -> int:
        try:
            x = int(text)
        except ValueError:
            raise argparse.ArgumentTypeError(f"expected {want}, got {text!r}") from None
        if (ge is not None and x < ge) or (le is not None and x > le):
            raise argparse.ArgumentTypeError(f"expected {want}, got {text!r}")
        return x

    parse.__name__ = "integer"
    return parse


def positive_int(text: str) -> int:
    return integer(ge=1)(text)


def error(message: str) -> int:
    """Print the one ``error:`` line; returns the exit status of bad input."""
    print(f"error: {message}", file=sys.stderr, flush=True)
    return EXIT_BAD_INPUT


def interrupted(what: str, kept: str) -> int:
    """Print the one line of an interrupt (what was running, what was kept); returns 130."""
    print(f"interrupted: {what}; {kept}", file=sys.stderr, flush=True)
    return EXIT_INTERRUPTED


def kept(path: str | Path | None) -> str:
    """What an interrupted command left at its output, in words: outputs are written all at once
    (``sumo_rlcf.util.outputs``), so nothing, or the earlier output untouched."""
    if path is None:
        return "nothing written"
    p = Path(path)
    return f"{p} kept as it was" if p.exists() else f"nothing written to {p}"


def parse_seeds(text: str, top: int = 2**32 - 1) -> list[int]:
    """``"1-10"``, ``"1,3,5"``, ``"7"`` or a mix (``"1-3,8"``) to a list of distinct seeds, in the order given."""
    seeds: list[int] = []
    for part in text.split(","):
        m = re.fullmatch(r"\s*(\d+)\s*(?:-\s*(\d+)\s*)?", part)
        if not m:
            raise ValueError(f"--seeds {text!r}: expected seeds like 1-10, 1,3,5 or 7")
        lo, hi = int(m[1]), int(m[2] or m[1])
        if hi < lo:
            raise ValueError(f"--seeds {text!r}: the range {lo}-{hi} runs backwards")
        if hi > top:
            raise ValueError(f"--seeds {text!r}: seeds go up to {top}")
        seeds.extend(s for s in range(lo, hi + 1) if s not in seeds)
    return seeds
