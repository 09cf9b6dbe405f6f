"""Link URLs -> transports, resolved lazily the way python-can resolves interfaces.

Forms (see ``docs/links.md``):

* ``mavlink:<pymavlink connection string>``, e.g. ``mavlink:udpout:127.0.0.1:14550``
* ``can:<python-can interface>:<channel>``, e.g. ``can:virtual:vehicle``
* ``sil:`` or ``sil:<options>``, the in-process SIL plant (registered by the ``sim`` package
  through the ``firmware_iface.transports`` entry point group, so this package never imports it)

A transport module is imported only when its scheme is used, so a missing optional driver fails
only when chosen.
"""

from __future__ import annotations

import importlib
from importlib.metadata import entry_points
from typing import Any

from firmware_iface.errors import LinkConfigError
from firmware_iface.link import Link

ENTRY_POINT_GROUP = "firmware_iface.transports"

BUILTIN_TRANSPORTS: dict[str, tuple[str, str]] = {
    "mavlink": ("firmware_iface.transports.mavlink", "MavlinkLink"),
    "can": ("firmware_iface.transports.can", "CanLink"),
}


def split_url(url: str) -> tuple[str, str]:
    """Split ``scheme:rest`` into its scheme (lower case) and the transport-specific rest.

    Raises:
        LinkConfigError: no scheme.
    """
    if not isinstance(url, str) or ":" not in url:
        raise LinkConfigError(f"link URL {url!r} has no scheme; expected e.g. 'sil:', 'mavlink:udpout:127.0.0.1:14550'")
    scheme, rest = url.split(":", 1)
    if not scheme:
        raise LinkConfigError(f"link URL {url!r} has an empty scheme")
    return scheme.lower(), rest


def transport_class(scheme: str) -> type[Link]:
    """The link class for a URL scheme, importing its module now.

    Raises:
        LinkConfigError: unknown scheme, or its module failed to import.
    """
    if scheme in BUILTIN_TRANSPORTS:
        module_name, class_name = BUILTIN_TRANSPORTS[scheme]
        try:
            return getattr(importlib.import_module(module_name), class_name)
        except (ImportError, AttributeError) as exc:
            raise LinkConfigError(f"transport {scheme!r} is unavailable: {exc}") from exc
    for ep in entry_points(group=ENTRY_POINT_GROUP):
        if ep.name == scheme:
            try:
                return ep.load()
            except (ImportError, AttributeError) as exc:
                raise LinkConfigError(f"transport {scheme!r} ({ep.value}) is unavailable: {exc}") from exc
    known = sorted(set(BUILTIN_TRANSPORTS) | {ep.name for ep in entry_points(group=ENTRY_POINT_GROUP)})
    raise LinkConfigError(f"unknown link scheme {scheme!r}; known: {', '.join(known)}")


def open_link(url: str, **options: Any) -> Link:
    """Make (not yet connect) the link for ``url``; ``options`` go to the transport's constructor.

    Raises:
        LinkConfigError: malformed URL or unknown transport.
    """
    scheme, _ = split_url(url)
    return transport_class(scheme)(url, **options)
