"""The foxglove-sdk's log records, once per client drop.

The SDK logs through Python's :mod:`logging` (loggers ``foxglove.*``). When a client goes
away without a close frame, its sender fails on every message still queued for it, and each
failure is a record ``Error sending message to client ADDR: ... Broken pipe``: up to the
server's ``backlog`` lines for one drop. :class:`OncePerClient` lets the first error of a
client connection through and drops the rest of that connection's errors (counted in
``suppressed``); the SDK's ``Registered client ADDR`` starts a new connection at ``ADDR``.
"""
from __future__ import annotations

import logging
import re
import threading

#: an error record of one client connection (the SDK's wording, foxglove-sdk 0.30)
CLIENT_ERROR = re.compile(r'Error (?:sending message to|receiving from) client (\S+): ')
#: a new client connection
CLIENT_REGISTERED = re.compile(r'Registered client (\S+)$')
#: appended to the one error line a dropped client gets
ONCE_NOTE = ' (further errors of this client connection are not logged)'


class OncePerClient(logging.Filter):
    """Pass the first error record of each client connection; drop its later ones."""

    def __init__(self):
        super().__init__()
        self._lock = threading.Lock()
        self._reported: set[str] = set()
        self.suppressed = 0

    def filter(self, record: logging.LogRecord) -> bool:
        """Return whether ``record`` is logged (marking a passed client error once-only)."""
        text = record.getMessage()
        new = CLIENT_REGISTERED.search(text)
        if new is not None:
            with self._lock:
                self._reported.discard(new.group(1))
            return True
        error = CLIENT_ERROR.search(text)
        if error is None:
            return True
        with self._lock:
            if error.group(1) in self._reported:
                self.suppressed += 1
                return False
            self._reported.add(error.group(1))
        record.msg, record.args = text + ONCE_NOTE, None
        return True


class ForwardHandler(logging.Handler):
    """Hand records of ``level`` and above to ``log(level, text)`` (e.g. a ROS logger)."""

    def __init__(self, log, level: int = logging.WARNING):
        super().__init__(logging.NOTSET)   # lower records still reach the filters
        self._log = log
        self._min = level

    def emit(self, record: logging.LogRecord) -> None:
        """Forward ``record`` if its level is at least the handler's minimum."""
        if record.levelno < self._min:
            return
        try:
            self._log(record.levelno, f'{record.name}: {record.getMessage()}')
        except Exception:  # a failing log call must not reach the SDK's threads
            self.handleError(record)


def route_sdk_logs(log, logger_name: str = 'foxglove') -> OncePerClient:
    """Send the SDK's warnings and errors to ``log(level, text)``, one error per client drop.

    The ``foxglove`` logger gets a :class:`ForwardHandler` with a :class:`OncePerClient`
    filter, level INFO (the filter needs the INFO records of new connections; only WARNING
    and above are forwarded) and no propagation (no second copy through the root logger).
    Call it before the server starts. Returns the filter (its ``suppressed`` count).
    """
    logger = logging.getLogger(logger_name)
    once = OncePerClient()
    handler = ForwardHandler(log)
    handler.addFilter(once)
    for old in [h for h in logger.handlers if isinstance(h, ForwardHandler)]:
        logger.removeHandler(old)
    logger.addHandler(handler)
    logger.setLevel(logging.INFO)
    logger.propagate = False
    return once
