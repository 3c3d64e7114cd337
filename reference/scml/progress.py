"""Progress bars on a terminal, silence otherwise."""
from __future__ import annotations

import sys
from contextlib import contextmanager

from tqdm import tqdm


@contextmanager
def progress_bar(total: int, description: str):
    """A tqdm bar on stderr when it is a terminal; a no-op otherwise."""
    bar = tqdm(total=total, desc=description, unit="img", leave=False, disable=not sys.stderr.isatty())
    try:
        yield bar
    finally:
        bar.close()
