"""Pinned npm packages for the tests that run Foxglove's own TypeScript code under node.

:func:`npm_folder` installs the packages into a fresh folder and returns it; it skips
the test where node/npm are not installed or npm's registry cannot be reached, and fails
on anything else (a version gone, a broken package).
"""

from __future__ import annotations

import shutil
import subprocess
from pathlib import Path

_OFFLINE = ("ENOTFOUND", "EAI_AGAIN", "ECONNREFUSED", "ECONNRESET", "ETIMEDOUT", "ENETUNREACH")


def npm_folder(d: Path, packages: list[str], scripts: list[Path]) -> Path:
    """``packages`` (each ``name@version``) installed into ``d``, ``scripts`` copied beside them."""
    import pytest

    if not (shutil.which("node") and shutil.which("npm")):
        pytest.skip("node/npm not installed")
    (d / "package.json").write_text('{"name": "umsnn-js-check", "private": true}')
    try:
        r = subprocess.run(
            ["npm", "install", "--no-audit", "--no-fund", *packages],
            check=False,
            cwd=d,
            capture_output=True,
            text=True,
            timeout=240,
        )
    except subprocess.TimeoutExpired:
        pytest.skip("npm install timed out (no registry?)")
    if r.returncode != 0 and any(code in r.stderr for code in _OFFLINE):
        pytest.skip("npm's registry is not reachable")
    assert r.returncode == 0, r.stderr
    for s in scripts:
        shutil.copy(s, d / s.name)
    return d
