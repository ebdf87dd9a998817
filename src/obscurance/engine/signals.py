"""Signals: SIGINT (Ctrl-C) and SIGTERM become exceptions in the main thread, so that cleanup
(temporary files, open outputs) runs before the process ends.

* :class:`Interrupted` is the exception (a :class:`KeyboardInterrupt`); its
  :attr:`~Interrupted.exit_status` is the shell's convention, 128 + the signal's number
  (130 for SIGINT, 143 for SIGTERM).
* :class:`terminate_as_interrupt` raises it from the signal handler.
* :func:`interrupted` tells the workers not to wait for the kernels still running (they are
  abandoned: the process ends without their results).
"""

from __future__ import annotations

import signal
import threading

_INTERRUPTED = threading.Event()


class Interrupted(KeyboardInterrupt):
    """A run stopped by SIGINT or SIGTERM.

    Parameters
    ----------
    signum : int
        The signal received.
    """

    def __init__(self, signum: int = signal.SIGINT):
        super().__init__(signal.Signals(signum).name)
        self.signum = int(signum)

    @property
    def exit_status(self) -> int:
        """128 + the signal's number: 130 for SIGINT, 143 for SIGTERM."""
        return 128 + self.signum


def exit_status(exc: BaseException) -> int:
    """The exit status for an interruption (130 for a plain KeyboardInterrupt)."""
    return getattr(exc, "exit_status", 128 + int(signal.SIGINT))


def interrupted() -> bool:
    """Whether SIGINT or SIGTERM arrived in this process (under one of the handlers here)."""
    return _INTERRUPTED.is_set()


def _record(signum: int) -> None:
    _INTERRUPTED.set()


class terminate_as_interrupt:
    """Within the block, SIGTERM and SIGINT raise :class:`Interrupted` so that cleanup runs.

    A signal that arrives while Python runs code whose exceptions are discarded (an import's
    lock callback, a finaliser) would be lost with it; it is also remembered, and
    :meth:`check`, called by the writing loop between windows, raises it.
    """

    def __enter__(self) -> terminate_as_interrupt:
        self.received: int | None = None
        self._previous: dict = {}
        if in_main_thread():
            for signum in (signal.SIGINT, signal.SIGTERM):
                if signal.getsignal(signum) is not signal.SIG_IGN:
                    self._previous[signum] = signal.signal(signum, self._raise)
        return self

    def _raise(self, signum, frame):  # noqa: ANN001 - signal handler signature
        _record(signum)
        self.received = signum
        raise Interrupted(signum)

    def check(self) -> None:
        """Raise :class:`Interrupted` if a signal arrived and was swallowed on the way."""
        if self.received is not None:
            raise Interrupted(self.received)

    def __exit__(self, *exc: object) -> None:
        for signum, handler in self._previous.items():
            signal.signal(signum, handler)


def in_main_thread() -> bool:
    """Whether this is the main thread (the only one that may set signal handlers)."""
    return threading.current_thread() is threading.main_thread()
