"""`dsecmod mirror`: a local DSEC mirror that `dsecmod download` reads (pack sequence folders, serve a folder)."""

from __future__ import annotations

import argparse

SUMMARY = "a local DSEC mirror for dsecmod download: pack sequence folders into the server's layout, serve it"
DESCRIPTION = """\
pack: write DSEC sequence folders (DSEC's layout, e.g. from dsecmod synth) as the download server
      lays them out: MIRROR/<train|test>/<seq>/<seq>_events_left.zip, _images_rectified_left.zip,
      _calibration.zip, _image_timestamps.txt, _image_exposure_timestamps_left.txt.
serve: serve a mirror folder (packed, or a lab's copy of the official files) over HTTP with what
      resuming needs (HEAD, Content-Length, Last-Modified, ETag, Range requests; Python's own
      http.server ignores Range, so downloads from it cannot resume). Ctrl-C stops it.

example:
  dsecmod mirror pack data/synth_day --out mirror
  dsecmod mirror serve mirror --port 8000 &
  dsecmod download train/synth_day --out dsec --base-url http://127.0.0.1:8000"""


def configure(parser: argparse.ArgumentParser) -> None:
    """Add the arguments of `dsecmod mirror`: its actions pack (sequence folders into a mirror folder) and serve (a
    mirror folder over HTTP)."""
    sub = parser.add_subparsers(dest="mirror_command", metavar="ACTION", required=True)
    pack = sub.add_parser(
        "pack",
        help="write DSEC sequence folders in the download server's layout",
        description="Write each sequence folder's five DSEC-MOD files into MIRROR/<part>/<seq>/.",
    )
    pack.add_argument("sequences", nargs="+", metavar="SEQ_DIR", help="DSEC sequence folders")
    pack.add_argument("--out", required=True, metavar="MIRROR", help="the mirror folder (created)")
    pack.add_argument(
        "--part",
        choices=("train", "test"),
        default="train",
        help="the server folder they go under (default: %(default)s)",
    )
    pack.add_argument(
        "--nested", action="store_true", help="put each zip's members under a folder instead of at its root"
    )
    serve = sub.add_parser(
        "serve",
        help="serve a mirror folder over HTTP with Range support",
        description="Serve MIRROR (holding train/ and test/) until Ctrl-C.",
    )
    serve.add_argument("mirror", metavar="MIRROR", help="the mirror folder")
    serve.add_argument("--host", default="127.0.0.1", help="address to listen on (default: %(default)s)")
    serve.add_argument("--port", type=_port, default=8000, help="port (default: %(default)s; 0: a free one)")


MAX_PORT = 65535


def _port(text: str) -> int:
    """A TCP port number, 0 (a free one) to 65535; anything else is argparse's usage error."""
    try:
        port = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"'{text}' is not a port number (0-{MAX_PORT})") from None
    if not 0 <= port <= MAX_PORT:
        raise argparse.ArgumentTypeError(f"{port} is not a port number (0-{MAX_PORT})")
    return port


def main(args: argparse.Namespace) -> int:
    """Run `dsecmod mirror pack | serve`: write each sequence's files in the server's layout, or serve the mirror until
    Ctrl-C; exit status 0 (a port that cannot be listened on is a DsecmodError, status 1)."""
    from dsecmod.download.mirror import MirrorServer, pack_sequence
    from dsecmod.errors import DsecmodError

    if args.mirror_command == "pack":
        for folder in args.sequences:
            written = pack_sequence(folder, args.out, args.part, args.nested)
            print(f"{folder} -> {written[0].parent}/ ({sum(p.stat().st_size for p in written) / 1e6:.1f} MB)")
        return 0
    try:
        server = MirrorServer(args.mirror, args.host, args.port)
    except OSError as exc:
        raise DsecmodError(
            f"cannot listen on {args.host}:{args.port} ({exc.strerror or exc})",
            None,
            "choose another --port (0 picks a free one)",
        ) from None
    print(
        f"serving {args.mirror} at {server.url} (Ctrl-C stops); dsecmod download ... --base-url {server.url}",
        flush=True,
    )
    try:
        server.serve_forever()
    except KeyboardInterrupt:
        pass
    finally:
        server.server_close()
    return 0
