"""Progress bars (tqdm) that suit where stderr goes.

On a terminal a bar redraws in place every ``mininterval`` seconds. When stderr is a file
or a pipe (a log, CI, ``nohup``), every redraw would be one more line in it, so the bar
prints at most once per :data:`FILE_INTERVAL_S` seconds (plus its first and last state),
in ASCII: a bar that runs for an hour adds about 120 lines to a log, not thousands.
"""

from __future__ import annotations

import sys

FILE_INTERVAL_S = 30.0  # s between two prints of a bar into a file or pipe


def bar(file=None, **kw):
    """A ``tqdm`` bar on ``file`` (default stderr) with ``kw``; rare and ASCII when not a tty."""
    from tqdm import tqdm

    file = sys.stderr if file is None else file
    isatty = getattr(file, "isatty", None)
    if not (isatty is not None and isatty()):
        # mininterval: between two prints on update; maxinterval: tqdm's monitor thread
        # otherwise forces a print every 10 s of a slow bar
        kw.update(
            mininterval=max(kw.get("mininterval", 0.1), FILE_INTERVAL_S),
            maxinterval=max(kw.get("maxinterval", 10.0), FILE_INTERVAL_S),
            ascii=True,
            dynamic_ncols=False,
            ncols=kw.get("ncols", 100),
        )
    return tqdm(file=file, **kw)
