"""Signals: SIGINT (Ctrl-C) and SIGTERM become exceptions in the main thread, so that cleanup
(temporary files, open outputs) runs before the process ends."""

from __future__ import annotations

import signal
import threading


class deferred_interrupts:
    """Within the block, SIGINT and SIGTERM are recorded; on leaving, KeyboardInterrupt."""

    def __enter__(self) -> None:
        self._received: list[int] = []
        self._previous: dict = {}
        if not in_main_thread():
            return
        for signum in (signal.SIGINT, signal.SIGTERM):
            if signal.getsignal(signum) is not signal.SIG_IGN:
                self._previous[signum] = signal.signal(signum, self._record)

    def _record(self, signum, frame):  # noqa: ANN001 - signal handler signature
        self._received.append(signum)

    def __exit__(self, exc_type, *exc: object) -> None:
        for signum, handler in self._previous.items():
            signal.signal(signum, handler)
        if self._received and exc_type is None:
            raise KeyboardInterrupt


class terminate_as_interrupt:
    """Within the block, SIGTERM (and SIGINT) raise KeyboardInterrupt so that cleanup runs.

    A signal that arrives while Python runs code whose exceptions are discarded (an import's
    lock callback, a finaliser) would be lost with it; it is also remembered, and
    :meth:`check`, called by the writing loop between windows, raises it.
    """

    def __enter__(self) -> terminate_as_interrupt:
        self.received = False
        self._previous: dict = {}
        if in_main_thread():
            for signum in (signal.SIGINT, signal.SIGTERM):
                if signal.getsignal(signum) is not signal.SIG_IGN:
                    self._previous[signum] = signal.signal(signum, self._raise)
        return self

    def _raise(self, signum, frame):  # noqa: ANN001 - signal handler signature
        self.received = True
        raise KeyboardInterrupt

    def check(self) -> None:
        """Raise KeyboardInterrupt if a signal arrived and was swallowed on the way."""
        if self.received:
            raise KeyboardInterrupt

    def __exit__(self, *exc: object) -> None:
        for signum, handler in self._previous.items():
            signal.signal(signum, handler)


def in_main_thread() -> bool:
    """Whether this is the main thread (the only one that may set signal handlers)."""
    return threading.current_thread() is threading.main_thread()
