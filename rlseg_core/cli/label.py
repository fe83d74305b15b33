"""``rlseg label``: label a camera folder's frames in the browser."""

from __future__ import annotations

from pathlib import Path

from rlseg_core.cli.common import open_registry
from rlseg_core.errors import printable


def cmd_label(args) -> int:
    import webbrowser

    from rlseg_core.labelling.server import make_server
    from rlseg_core.labelling.session import LabelSession

    session = LabelSession(args.folder, args.class_name, open_registry(args))
    if session.added:
        print(
            f"{printable(session.class_name)} -> class {session.class_id} (new: added to "
            f"{session.folder / 'label_space.json'})"
        )
    server = make_server(session, args.host, args.port)
    done, total = len(session.labelled()), len(session.frame_ids)
    print(
        f"labelling {printable(session.class_name)} in {session.folder}: {done} of {total} "
        f"frames saved; open {server.url} (Ctrl-C ends)"
    )
    if not args.no_browser:
        webbrowser.open(server.url)
    try:
        server.serve_forever(poll_interval=0.2)
    except KeyboardInterrupt:
        print(f"\n{len(session.labelled())} of {total} frames saved in {session.folder / 'label'}")
    finally:
        server.server_close()
    return 0


def add_commands(sub, parents) -> None:
    p = sub.add_parser(
        "label",
        parents=[parents.common],
        help="label a camera folder's frames in the browser, region by region",
    )
    p.add_argument("folder", type=Path, help="camera folder (rgb/, depth/, intrinsics)")
    p.add_argument("--class", dest="class_name", required=True, help="the class to label")
    p.add_argument("--port", type=int, default=0, help="port (default: a free one)")
    p.add_argument("--host", default="127.0.0.1", help="loopback address (default: %(default)s)")
    p.add_argument("--no-browser", action="store_true", help="print the address only")
    p.set_defaults(func=cmd_label)
