"""How every command ends on an error: one line on stderr, `error: ` and what went wrong, and its exit
status (2: bad input, named, before or during the work; 1: a failure that is not the input's; 130:
interrupted). A stage, sweep, study and the params, track, collect and headline commands all end here."""

from __future__ import annotations

import sys
from typing import NoReturn


def fail(error: BaseException | str, status: int = 2) -> NoReturn:
    print(f"error: {error}", file=sys.stderr)
    raise SystemExit(status) from None
