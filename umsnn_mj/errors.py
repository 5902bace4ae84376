"""Typed errors. The CLI turns each into one line on stderr and a non-zero exit."""


class UmsnnError(Exception):
    """Base class for errors a user can fix (bad input, bad config, bad file)."""

    exit_code = 2


class ConfigError(UmsnnError, ValueError):
    """A config value, override, preset or plant name is not allowed."""


class ModelError(UmsnnError):
    """An MJCF file is missing or malformed."""


class LogError(UmsnnError):
    """A log file is missing, truncated or of the wrong kind."""


class DivergenceError(UmsnnError):
    """A closed-loop run left its bounds (non-finite or too large state/torque)."""

    exit_code = 3


class ToleranceError(UmsnnError):
    """A cross-check exceeded its tolerance."""

    exit_code = 1


SIGNAL_EXIT = {"SIGINT": 130, "SIGTERM": 143, "SIGHUP": 129}  # 128 + the signal's number


class Interrupted(KeyboardInterrupt):
    """A stop signal (SIGINT, SIGTERM or SIGHUP) raised as an exception in the main thread.

    A subclass of KeyboardInterrupt, so every ``except KeyboardInterrupt`` that keeps data
    (a sweep's consolidation, a writer's footer) treats SIGTERM and SIGHUP as it treats
    Ctrl-C; ``exit_code`` is 128 + the signal's number."""

    def __init__(self, signame: str = "SIGINT"):
        super().__init__(signame)
        self.signame = signame

    @property
    def exit_code(self) -> int:
        return SIGNAL_EXIT.get(self.signame, 130)


def signal_exit_code(exc: BaseException) -> int:
    """The exit code of a KeyboardInterrupt: its signal's (Interrupted) or SIGINT's (130)."""
    return exc.exit_code if isinstance(exc, Interrupted) else SIGNAL_EXIT["SIGINT"]


def signame_of(exc: BaseException) -> str:
    return exc.signame if isinstance(exc, Interrupted) else "SIGINT"


def raise_on_signals(signals=("SIGTERM", "SIGHUP")) -> dict:
    """Make SIGTERM and SIGHUP raise :class:`Interrupted` in the main thread (SIGINT raises
    KeyboardInterrupt already); returns the previous handlers. Commands that stop on their
    own terms (``run``) install their own handlers inside this."""
    import signal
    import threading

    old: dict = {}
    if threading.current_thread() is not threading.main_thread():
        return old

    def handler(signum, frame):
        raise Interrupted(signal.Signals(signum).name)

    for name in signals:
        if hasattr(signal, name):
            old[name] = signal.signal(getattr(signal, name), handler)
    return old


def check_output_file(path, *, force: bool = False, what: str = "output") -> None:
    """Refuse (ConfigError, one line) an output file that cannot or may not be written:
    an existing file without ``force``, a directory, a parent that is a file, a parent
    folder that cannot be written. Creates nothing."""
    import os
    from pathlib import Path

    p = Path(path)
    if p.is_dir():
        raise ConfigError(f"{what} {p} is a directory: give a file name")
    if p.exists() and not force:
        raise ConfigError(f"{what} {p} exists: choose another path or pass --force to overwrite it")
    parent = p.absolute().parent
    q = parent
    while not q.exists() and q != q.parent:
        q = q.parent
    if not q.is_dir():
        raise ConfigError(f"{what} {p}: {q} is a file, not a folder; choose another path")
    if not os.access(q, os.W_OK | os.X_OK) or _read_only_fs(q):
        raise ConfigError(f"{what} {p}: {q} cannot be written (read-only); choose another path")


def check_output_dir(path, *, what: str = "output folder") -> None:
    """Refuse (ConfigError, one line) an output folder that is a file, lies under a file or
    cannot be written. Creates nothing."""
    import os
    from pathlib import Path

    p = Path(path)
    q = p.absolute()
    while not q.exists() and q != q.parent:
        q = q.parent
    if not q.is_dir():
        where = "is a file" if q == p.absolute() else f"lies under the file {q}"
        raise ConfigError(f"{what} {p} {where}: choose another path")
    if not os.access(q, os.W_OK | os.X_OK) or _read_only_fs(q):
        raise ConfigError(f"{what} {p}: {q} cannot be written (read-only); choose another path")


def _read_only_fs(path) -> bool:
    """True if ``path`` is on a file system mounted read-only (os.access says yes to root)."""
    import os

    try:
        return bool(os.statvfs(path).f_flag & os.ST_RDONLY)
    except (OSError, AttributeError):
        return False


def os_error_text(exc: OSError) -> str:
    """An OSError as a short phrase (``no space left on the device``, ``permission denied``)."""
    import errno

    if exc.errno in (errno.ENOSPC, errno.EDQUOT):
        return "no space left on the device (ENOSPC)"
    if exc.errno == errno.EROFS:
        return "read-only file system"
    return (exc.strerror or str(exc)).lower()
