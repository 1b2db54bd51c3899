"""Entry-point wrapper: bad input (config, data, checkpoint) ends with one clear line and exit code 2."""

from __future__ import annotations

import sys
from typing import Callable, Sequence


def run_cli(main: Callable[[Sequence[str]], object], argv: Sequence[str]) -> None:
    try:
        main(argv)
    except (ValueError, FileNotFoundError) as err:
        print(f"error: {err}", file=sys.stderr)
        raise SystemExit(2) from None
