"""``pycollide view OUT.rrd``: open a recording in the rerun viewer."""
from __future__ import annotations

from ..io.viewer import view

HELP = "open a recording in the rerun viewer"


def add_arguments(parser) -> None:
    parser.add_argument("rrd", help="recording file")
    parser.add_argument("--bind", default="127.0.0.1", help="address the viewer binds (default %(default)s)")
    parser.add_argument("--port", type=int, default=None)


def run(args) -> int:
    return view(args.rrd, bind=args.bind, port=args.port)
