"""The live connection to a running viewer: the URL forms ``connect`` accepts, and a
check that something listens there before the recording starts."""
from __future__ import annotations

import socket
import urllib.parse
from typing import Optional

DEFAULT_CONNECT_URL = "rerun+http://127.0.0.1:9876/proxy"


class ViewerNotListening(ConnectionError):
    """``connect`` named an address where no viewer accepts connections."""


def connect_url(connect) -> Optional[str]:
    """None/False -> None; True or "" -> :data:`DEFAULT_CONNECT_URL`; a port (int or
    digits) -> that port on 127.0.0.1; anything else is taken as the URL."""
    if connect is None or connect is False:
        return None
    if connect is True or connect == "":
        return DEFAULT_CONNECT_URL
    if isinstance(connect, int) or (isinstance(connect, str) and connect.isdigit()):
        return f"rerun+http://127.0.0.1:{int(connect)}/proxy"
    return str(connect)


def parse_viewer_url(url: str) -> tuple:
    """(host, port) of a viewer URL; :class:`ValueError` with one line for anything else."""
    try:
        u = urllib.parse.urlparse(url)
        port = u.port
    except ValueError as e:
        raise ValueError(f"bad viewer URL {url!r}: {e}") from None
    if u.scheme not in ("rerun", "rerun+http", "rerun+https") or u.path != "/proxy":
        raise ValueError(f"bad viewer URL {url!r}: expected rerun+http://HOST:PORT/proxy "
                         "(schemes rerun://, rerun+http://, rerun+https://; path /proxy)")
    host = u.hostname or "127.0.0.1"
    port = port or (443 if u.scheme in ("rerun", "rerun+https") else 9876)
    return host, port


def check_listening(url: str, timeout: float = 2.0) -> None:
    """Raise :class:`ValueError` for a URL that is no viewer's, :class:`ViewerNotListening`
    when a TCP connection to its host and port fails within ``timeout`` seconds."""
    host, port = parse_viewer_url(url)
    try:
        with socket.create_connection((host, port), timeout=timeout):
            pass
    except (OSError, UnicodeError) as err:
        raise ViewerNotListening(
            f"no Rerun viewer is listening at {url} ({getattr(err, 'strerror', None) or err}); "
            f"start one first (e.g. `rerun --bind 127.0.0.1 --port {port}`), or record to a "
            "file with --rrd"
        ) from None
