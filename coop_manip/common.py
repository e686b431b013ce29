"""What every stage may use to talk to a person and to the process: an error on one line, a
duration for humans, file names that fit, a progress line on a terminal, and signals held
or handled once (the command line's own conventions are in coop_manip.cli.console)."""

from __future__ import annotations

import contextlib
import math
import os
import signal
import sys
import time
from collections.abc import Iterator
from pathlib import Path
from typing import Any


def one_line(text: object) -> str:
    """`text` on one line, its whitespace runs folded to single spaces."""
    return " ".join(str(text).split())


def describe(exc: BaseException) -> str:
    """An exception on one line: `Type: message`, or `Type` when it has no message."""
    text = one_line(exc)
    return f"{type(exc).__name__}: {text}" if text else type(exc).__name__


def clock(seconds: float) -> str:
    """A wall-clock duration for humans: ``42 s``, ``3 min 05 s``, ``1 h 02 min``."""
    s = max(round(seconds), 0)
    if s < 60:
        return f"{s} s"
    if s < 3600:
        return f"{s // 60} min {s % 60:02d} s"
    return f"{s // 3600} h {s % 3600 // 60:02d} min"


NAME_MAX = 255  # bytes in one file name (ext4, xfs, btrfs, tmpfs)
PATH_MAX = 4096  # bytes in a path, its terminating NUL included (Linux)


def unnameable(path: Path) -> str | None:
    """Why the system cannot name `path` (a part over NAME_MAX bytes, or the whole over
    PATH_MAX), in one line; None where it can. Checked before anything runs, not when the
    output is renamed."""
    for part in path.parts:
        size = len(os.fsencode(part))
        if size > NAME_MAX:
            shown = part if len(part) <= 40 else f"{part[:20]}...{part[-12:]}"
            return f"output name too long: {shown} is {size} bytes, the limit is {NAME_MAX}"
    size = len(os.fsencode(path.absolute()))
    if size >= PATH_MAX:
        return f"output path too long: {size} bytes, the limit is {PATH_MAX - 1}"
    return None


def fitting_name(name: str, extra: str, *, before: str = "") -> str:
    """`before + name + extra`, with `name` shortened (a hash of it kept) so that the whole
    fits in NAME_MAX bytes: a legal output name must give legal temporary names."""
    whole = before + name + extra
    if len(whole.encode()) <= NAME_MAX:
        return whole
    import hashlib

    tag = "~" + hashlib.sha1(name.encode()).hexdigest()[:8]
    room = NAME_MAX - len((before + tag + extra).encode())
    short = name.encode()[:room].decode(errors="ignore")
    return before + short + tag + extra


def cannot_write_in(directory: object) -> OSError | None:
    """The error creating a file in `directory` raises, or None when it can: tried, not
    guessed from permission bits or free space (root may write nowhere in /proc, which
    reports 0 bytes free)."""
    import tempfile

    try:
        with tempfile.NamedTemporaryFile(dir=directory, prefix=".probe."):
            return None
    except OSError as error:
        return error


class Terminated(KeyboardInterrupt):
    """SIGTERM during a command that stops as on Ctrl-C (`interrupts_once`): it then exits
    with 143 (128 + SIGTERM)."""


def _deaf() -> None:
    """Ctrl-C and SIGTERM ignored from now on (main thread only)."""
    for number in (signal.SIGINT, signal.SIGTERM):
        signal.signal(number, signal.SIG_IGN)


_RECEIVED: list[int] = []  # the signal `_interrupted_once` took, if one came


def signal_received() -> int | None:
    """The signal (SIGINT or SIGTERM) that interrupted this command, or None. Where the
    handler's exception was swallowed or wrapped (a signal inside a ctypes call comes out
    as ctypes.ArgumentError), this still tells the command why it is ending."""
    return _RECEIVED[0] if _RECEIVED else None


def _interrupted_once(number: int, frame: object) -> None:
    _deaf()  # the first signal decides: a second must not interrupt the clean-up
    _RECEIVED.append(number)
    raise Terminated(number) if number == signal.SIGTERM else KeyboardInterrupt


def quiet_signal_races() -> None:
    """Drop CPython's report of a signal that came just as its handler became SIG_IGN
    ("Signal N ignored due to race condition", an unraisable OSError printed as a traceback
    on stderr): that signal was meant to be ignored. Any other unraisable exception goes to
    the hook that was there before. Installed once, for the rest of the process (a signal
    tripped before the switch is processed at some later point)."""
    previous = sys.unraisablehook
    if getattr(previous, "quiet_signal_races", False):
        return

    def hook(unraisable: Any) -> None:
        error = unraisable.exc_value
        if isinstance(error, OSError) and "ignored due to race condition" in str(error):
            return
        previous(unraisable)

    hook.quiet_signal_races = True  # type: ignore[attr-defined]
    sys.unraisablehook = hook


@contextlib.contextmanager
def signals_handled(handler: Any) -> Iterator[None]:
    """Ctrl-C and SIGTERM go to `handler` (a function, or signal.SIG_IGN) while inside; main
    thread only (elsewhere they keep their handling: signals go to the main thread). Once
    a signal has come to a function `handler`, both stay ignored after the block too: the
    command is ending, and a later signal must not turn its status into a traceback."""
    came: list[int] = []

    def noted(number: int, frame: object) -> Any:
        came.append(number)
        return handler(number, frame)

    installed = noted if callable(handler) else handler
    quiet_signal_races()
    previous = {}
    try:
        for number in (signal.SIGINT, signal.SIGTERM):
            previous[number] = signal.signal(number, installed)
    except (ValueError, OSError):  # not the main thread
        pass
    try:
        yield
    finally:
        if came and previous:
            _deaf()
        else:
            for number, old in previous.items():
                signal.signal(number, old)


def interrupts_once() -> contextlib.AbstractContextManager[None]:
    """While inside, the first Ctrl-C raises KeyboardInterrupt and the first SIGTERM
    Terminated; from then on both are ignored, inside the block and after it (a second
    Ctrl-C must not interrupt the clean-up: the workers stopped, a partial file removed)."""
    return signals_handled(_interrupted_once)


def signals_held() -> contextlib.AbstractContextManager[None]:
    """Ctrl-C and SIGTERM ignored while inside: for the clean-up that a second signal must
    not leave half done (a log or a video moved into place, workers stopped)."""
    return signals_handled(signal.SIG_IGN)


DEFERRED = frozenset({signal.SIGINT, signal.SIGTERM})  # what `signals_deferred` holds back


@contextlib.contextmanager
def signals_deferred() -> Iterator[None]:
    """Ctrl-C and SIGTERM held back while inside (blocked, then delivered on leaving), where
    the platform can block signals: for a fork, whose own hooks (logging's lock) a signal's
    exception would leave "ignored" with a traceback. A child forked inside inherits the
    block and must lift it (`signal.pthread_sigmask(signal.SIG_UNBLOCK, DEFERRED)`)."""
    if not hasattr(signal, "pthread_sigmask"):
        yield
        return
    signal.pthread_sigmask(signal.SIG_BLOCK, DEFERRED)
    try:
        yield
    finally:
        signal.pthread_sigmask(signal.SIG_UNBLOCK, DEFERRED)


class ProgressLine:
    """One updating line (``\\r``) on a terminal: `show(text)` redraws it, `clear()` erases
    it; nothing is written unless `stream` is a TTY and `enabled` is left true. With
    `interval` (s), `show` redraws at most that often, but always when `final`."""

    def __init__(self, stream: Any, *, interval: float = 0.0) -> None:
        self.stream = stream
        self.enabled = bool(getattr(stream, "isatty", lambda: False)())
        self.interval = interval
        self._last = -math.inf
        self._width = 0

    def show(self, text: str, *, final: bool = False) -> None:
        if not self.enabled:
            return
        now = time.monotonic()
        if not final and now - self._last < self.interval:
            return
        self._last = now
        self.stream.write("\r" + text + " " * max(self._width - len(text), 0))
        self.stream.flush()
        self._width = len(text)

    def clear(self) -> None:
        """Erase the line (if one was drawn)."""
        if self.enabled and self._width:
            self.stream.write("\r" + " " * self._width + "\r")
            self.stream.flush()
            self._width = 0
