"""Who a listening (``udpin``) MAVLink endpoint answers: a small table of proven peers that ages out.

pymavlink's ``udpin`` answers every address that ever sent it a datagram, forever, even one byte
of garbage: any host can make the vehicle stream telemetry to it, and many such senders cost the
vehicle its CPU. Here an address becomes a peer only once a datagram from it held a message that
passed the parser (with signing on: a correctly signed one), and stops being one after
``timeout_s`` without such a message. The table holds at most ``max_peers``; while it is full a
newcomer is turned away (and counted) rather than evicting a live peer such as the operator.
"""

from __future__ import annotations

import time
from collections.abc import Callable, Iterator

Address = tuple[str, int]

PEER_TIMEOUT_S = 5.0
"""A peer that sent nothing valid for this long is no longer answered, s (the bridge beats at 1 Hz)."""
MAX_PEERS = 8
"""Most peers answered at once (a bridge, a ground station or two, a logger)."""


class PeerTable:
    """Addresses that proved themselves, with the time each was last heard.

    Args:
        timeout_s: age after which a silent peer is dropped, s.
        max_peers: bound on the table.
        clock: monotonic time source, s.
    """

    def __init__(self, timeout_s: float = PEER_TIMEOUT_S, max_peers: int = MAX_PEERS,
                 clock: Callable[[], float] = time.monotonic) -> None:
        self.timeout_s = timeout_s
        self.max_peers = max_peers
        self._clock = clock
        self._seen: dict[Address, float] = {}
        self.refused = 0
        """Newcomers turned away because the table was full."""

    def __contains__(self, address: object) -> bool:
        return address in self._seen

    def __len__(self) -> int:
        return len(self._seen)

    def heard(self, address: Address) -> bool:
        """Record a valid message from ``address``; False if it is new and the table is full."""
        now = self._clock()
        if address not in self._seen:
            self._expire(now)
            if len(self._seen) >= self.max_peers:
                self.refused += 1
                return False
        self._seen[address] = now
        return True

    def live(self) -> Iterator[Address]:
        """The peers to answer now (silent ones are dropped first)."""
        self._expire(self._clock())
        return iter(list(self._seen))

    def _expire(self, now: float) -> None:
        for address, seen in list(self._seen.items()):
            if now - seen > self.timeout_s:
                del self._seen[address]
