"""A Foxglove viewer stand-in for benchmarks: subscribes to every advertised topic and counts messages.

    python benchmarks/foxglove_subscriber.py ws://127.0.0.1:PORT

Prints ``subscribed N`` once subscribed to N topics, then ``received M`` when the server closes.
"""

from __future__ import annotations

import json
import sys

from websockets.exceptions import ConnectionClosed
from websockets.sync.client import connect


def main() -> None:
    """Subscribe to everything, count until the server goes away."""
    url = sys.argv[1]
    received = 0
    with connect(url, subprotocols=["foxglove.sdk.v1", "foxglove.websocket.v1"]) as ws:  # type: ignore[list-item]
        subscribed: set[int] = set()
        try:
            while True:
                frame = ws.recv(timeout=60.0)
                if isinstance(frame, str):
                    msg = json.loads(frame)
                    if msg.get("op") == "advertise":
                        new = [ch["id"] for ch in msg["channels"] if ch["id"] not in subscribed]
                        ws.send(json.dumps({"op": "subscribe", "subscriptions": [
                            {"id": cid, "channelId": cid} for cid in new]}))
                        subscribed.update(new)
                        print(f"subscribed {len(subscribed)}", flush=True)
                else:
                    received += 1
        except (ConnectionClosed, TimeoutError):
            pass
    print(f"received {received}", flush=True)


if __name__ == "__main__":
    main()
