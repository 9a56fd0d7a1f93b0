"""Publishers, asyncio-friendly subscribers and JSON queryables on a Zenoh session.

Zenoh calls subscriber and queryable callbacks on its own threads. A :class:`Subscription`
hands each sample to the asyncio loop with ``loop.call_soon_threadsafe`` into a bounded
queue (oldest dropped and counted when full) and is consumed as an async iterator; it
undeclares itself on exit (``async with``).
"""

from __future__ import annotations

import asyncio
import logging
import time
from collections.abc import Callable, Iterable
from dataclasses import dataclass
from types import TracebackType
from typing import Any

import zenoh

from sonard.bus.codec import decode, encode
from sonard.bus.keys import Keys

log = logging.getLogger("sonard.bus")


# Quality of service per output key. Fault entries, safety stops and the per-cycle results
# must arrive ("every cycle, in order"): BLOCK congestion control (a peer that stops reading
# is disconnected after ``wait_before_close``, 0.5 s by default, see session.py, instead of
# stalling the daemon), pose ``express`` (no batching delay). Bulky or periodic records
# (echoes, status, map) may be dropped under congestion and go at low priority, on their own
# queue, so they never crowd out the results.
_QOS: dict[str, tuple[str, str, bool]] = {
    "safety/stop": ("BLOCK", "REAL_TIME", True),
    "faults": ("BLOCK", "INTERACTIVE_HIGH", True),
    "pose": ("BLOCK", "DATA_HIGH", True),
    "lines": ("BLOCK", "DATA_HIGH", False),
    "confidence": ("BLOCK", "DATA_HIGH", False),
    "echoes": ("DROP", "DATA_LOW", False),
    "status": ("DROP", "DATA_LOW", False),
    "map": ("DROP", "DATA_LOW", False),
}


def _declare(session: zenoh.Session, key: str, name: str) -> zenoh.Publisher:
    cc, prio, express = _QOS.get(name, ("DROP", "DATA", False))
    return session.declare_publisher(
        key,
        congestion_control=getattr(zenoh.CongestionControl, cc),
        priority=getattr(zenoh.Priority, prio),
        express=express,
    )


class Publishers:
    """One declared publisher per output key, created on first use; ``put(name, record)``."""

    def __init__(self, session: zenoh.Session, keys: Keys) -> None:
        self._session = session
        self._keys = keys
        self._pubs: dict[str, zenoh.Publisher] = {}
        self.published: dict[str, int] = {}
        self.errors = 0

    def declare(self, names: Iterable[str]) -> None:
        """Declare publishers ahead of the first put: Zenoh needs a moment to match a new
        publisher with remote subscribers, and samples put before that are not delivered."""
        for name in names:
            if name not in self._pubs:
                self._pubs[name] = _declare(self._session, self._keys.key(name), name)

    def put(self, name: str, record: Any) -> None:
        """Publish ``record`` as JSON on ``sonard/<robot>/<name>``; errors are logged, counted."""
        self.put_bytes(name, encode(record))

    def put_bytes(self, name: str, payload: bytes) -> None:
        pub = self._pubs.get(name)
        try:
            if pub is None:
                pub = _declare(self._session, self._keys.key(name), name)
                self._pubs[name] = pub
            pub.put(payload)
        except Exception as e:  # a closed session must not kill the caller
            self.errors += 1
            log.warning("publish on %s failed: %s", name, e)
            return
        self.published[name] = self.published.get(name, 0) + 1

    def close(self) -> None:
        for pub in self._pubs.values():
            try:
                pub.undeclare()  # type: ignore[no-untyped-call]
            except Exception as e:  # noqa: BLE001 - closing best-effort
                log.debug("undeclare failed: %s", e)
        self._pubs.clear()


@dataclass(frozen=True, slots=True)
class Received:
    """A sample received on a subscription (``mono`` = time.monotonic() at the callback)."""

    key: str
    payload: bytes
    mono: float

    def json(self) -> Any:
        return decode(self.payload)


class Subscription:
    """``async with Subscription(session, key) as sub: async for r in sub: ...``"""

    def __init__(self, session: zenoh.Session, key: str, maxsize: int = 1024) -> None:
        self._session = session
        self.key = key
        self._maxsize = maxsize
        self._queue: asyncio.Queue[Received] | None = None
        self._sub: zenoh.Subscriber[None] | None = None
        self.dropped = 0

    def _enqueue(self, item: Received) -> None:  # on the loop thread
        q = self._queue
        if q is None:
            return
        if q.full():
            q.get_nowait()
            self.dropped += 1
        q.put_nowait(item)

    def open(self) -> Subscription:
        loop = asyncio.get_running_loop()
        self._queue = asyncio.Queue(self._maxsize)

        def callback(sample: zenoh.Sample) -> None:  # on a zenoh thread
            item = Received(str(sample.key_expr), sample.payload.to_bytes(), time.monotonic())
            try:
                loop.call_soon_threadsafe(self._enqueue, item)
            except RuntimeError:  # the loop is closed: shutting down
                pass

        self._sub = self._session.declare_subscriber(self.key, callback)
        return self

    def close(self) -> None:
        sub, self._sub = self._sub, None
        self._queue = None
        if sub is not None:
            try:
                sub.undeclare()  # type: ignore[no-untyped-call]
            except Exception as e:  # noqa: BLE001 - session may already be closed
                log.debug("undeclare %s failed: %s", self.key, e)

    async def __aenter__(self) -> Subscription:
        return self.open()

    async def __aexit__(
        self,
        et: type[BaseException] | None,
        ev: BaseException | None,
        tb: TracebackType | None,
    ) -> None:
        self.close()

    def __aiter__(self) -> Subscription:
        return self

    async def __anext__(self) -> Received:
        q = self._queue
        if q is None:
            raise StopAsyncIteration
        return await q.get()

    async def get(self, wait_s: float | None = None) -> Received:
        """The next sample; ``TimeoutError`` after ``wait_s`` seconds."""
        q = self._queue
        if q is None:
            raise RuntimeError("subscription not open")
        return await asyncio.wait_for(q.get(), wait_s)


QueryHandler = Callable[[dict[str, str], bytes | None], Any]


def declare_json_queryable(
    session: zenoh.Session, key: str, handler: QueryHandler
) -> zenoh.Queryable[None]:
    """A queryable answering each query with ``encode(handler(parameters, payload))``.

    The handler runs on a Zenoh thread: it must only read thread-safe state (a snapshot) or
    hand work to the loop. An exception becomes a ``reply_err`` with its message.
    """

    def callback(query: zenoh.Query) -> None:
        try:
            raw: Any = query.parameters
            params = {str(k): str(v) for k, v in raw}
            body = None if query.payload is None else query.payload.to_bytes()
            try:
                answer = encode(handler(params, body))
            except Exception as e:  # a bad query must not kill the queryable
                log.warning("query on %s failed: %s", key, e)
                query.reply_err(encode({"error": str(e)}))
                return
            query.reply(key, answer)
        except Exception as e:  # noqa: BLE001 - e.g. the session closed meanwhile
            log.debug("reply on %s failed: %s", key, e)
        finally:
            # finalise now: a traceback holding the frame would delay the query's end
            query.drop()  # type: ignore[no-untyped-call]

    return session.declare_queryable(key, callback)


def query_json(session: zenoh.Session, selector: str, timeout: float = 2.0) -> list[Any]:
    """Blocking ``get``: the decoded JSON of every OK reply (errors become ``{"error": …}``)."""
    out: list[Any] = []
    for reply in session.get(selector, timeout=timeout):
        if reply.ok is not None:
            out.append(decode(reply.ok.payload.to_bytes()))
        elif reply.err is not None:
            try:
                out.append(decode(reply.err.payload.to_bytes()))
            except ValueError:
                out.append({"error": reply.err.payload.to_bytes().decode("utf-8", "replace")})
    return out
