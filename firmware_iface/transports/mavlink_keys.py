"""Where the bridge's MAVLink signing key comes from: a keyword, a key file, or the environment.

Never the command line in clear (it shows in ``ps`` and in the shell history). In order:

1. ``signing_key=`` given to the link (bytes or passphrase; for code that holds the key);
2. the link URL's ``signing_key_file=PATH`` option, e.g. ``mavlink:udpout:10.0.0.2:14550?signing_key_file=~/.mullaya/key``;
3. the environment: ``MULLAYA_SIGNING_KEY_FILE`` (a path) or ``MULLAYA_SIGNING_KEY`` (the key itself);
   setting both is an error.

A key file holds one line: 64 hex digits (the 32-byte key) or a passphrase (its SHA-256 is the key,
as MAVProxy's ``signing setup`` and ``hil sil --signing-key`` do). Like ssh, a key file that
its group or others may read is refused.
"""

from __future__ import annotations

import os
import re
import stat
from collections.abc import Mapping
from pathlib import Path

from firmware_iface.errors import LinkConfigError
from firmware_iface.transports.mavlink_io import signing_key

ENV_KEY = "MULLAYA_SIGNING_KEY"
ENV_KEY_FILE = "MULLAYA_SIGNING_KEY_FILE"
URL_OPTION = "signing_key_file"

_HEX_KEY = re.compile(r"^[0-9a-fA-F]{64}$")


def parse_key_text(text: str, origin: str) -> bytes:
    """The 32-byte key from a key file's or variable's text (64 hex digits, else a passphrase).

    Raises:
        LinkConfigError: empty.
    """
    line = text.strip().splitlines()[0].strip() if text.strip() else ""
    if not line:
        raise LinkConfigError(f"{origin}: empty MAVLink signing key")
    if _HEX_KEY.match(line):
        return bytes.fromhex(line)
    return signing_key(line)


def read_key_file(path: str | os.PathLike[str]) -> bytes:
    """The key in ``path`` (see the module docstring).

    Raises:
        LinkConfigError: unreadable, readable by group or others, or empty.
    """
    file = Path(path).expanduser()
    try:
        mode = file.stat().st_mode
        if mode & (stat.S_IRWXG | stat.S_IRWXO):
            raise LinkConfigError(f"MAVLink signing key file {file} is open to group/others "
                                  f"(mode {stat.S_IMODE(mode):o}); chmod 600 it")
        text = file.read_text(encoding="utf-8")
    except (OSError, UnicodeDecodeError) as exc:
        raise LinkConfigError(f"cannot read MAVLink signing key file {file}: {exc}") from exc
    return parse_key_text(text, str(file))


def resolve_key(given: bytes | str | None, url_file: str | None,
                environ: Mapping[str, str] | None = None) -> bytes | None:
    """The signing key from the first source that has one (module docstring), or None.

    Raises:
        LinkConfigError: a bad key, an unreadable key file, or both variables set.
    """
    if given is not None:
        return signing_key(given)
    if url_file is not None:
        return read_key_file(url_file)
    env = os.environ if environ is None else environ
    from_file, direct = env.get(ENV_KEY_FILE), env.get(ENV_KEY)
    if from_file and direct:
        raise LinkConfigError(f"set {ENV_KEY_FILE} or {ENV_KEY}, not both")
    if from_file:
        return read_key_file(from_file)
    if direct:
        return parse_key_text(direct, ENV_KEY)
    return None
