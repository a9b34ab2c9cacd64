"""`dsecmod download`: fetch the DSEC files DSEC-MOD needs, resumable, verified, unpacked."""

from __future__ import annotations

import argparse
import time

SUMMARY = "fetch the DSEC files DSEC-MOD needs: resumable, checked, unpacked into DSEC's layout"
DESCRIPTION = """\
Fetch, for each sequence, the five files of the DSEC server that DSEC-MOD needs (events_left.zip,
images_rectified_left.zip, calibration.zip, image_timestamps.txt, image_exposure_timestamps_left.txt;
no right camera, disparity or optical flow) and unpack them into OUT/<seq>/ in the layout that
`dsecmod info` and `dsecmod convert` read.

SEQ is a DSEC sequence name (zurich_city_13_a), a named set (dsec-mod: its 16 sequences,
dsec-mod-train, dsec-mod-test; dsec, dsec-train, dsec-test: all of DSEC), or train/NAME / test/NAME for a
sequence of a mirror that DSEC does not list. Each sequence's server folder (train/ or test/) is DSEC's
own split: four of DSEC-MOD's five test sequences are DSEC test sequences, zurich_city_09_b is a train one.

A rerun resumes: finished files are never fetched again, a partial one continues from its last byte
(HTTP Range); a dropped connection is retried with backoff within the run. Sizes are checked against the
server's Content-Length and each zip's CRCs before anything of it is unpacked; OUT/<seq>/download.json
records what was fetched (URL, size, sha256, Last-Modified), and `dsecmod info` reports a partial download.
The free disk space is checked before the first byte.

The base URL (the folder holding train/ and test/) is --base-url, else $DSECMOD_DSEC_URL (a lab mirror),
else the official server. `dsecmod mirror serve` serves such a folder.

examples:
  dsecmod download dsec-mod --out dsec --dry-run       # every file with its size, and the total
  dsecmod download dsec-mod --out dsec                 # ~50 GB for the 16 sequences
  dsecmod download zurich_city_13_a --out dsec --workers 2"""


def configure(parser: argparse.ArgumentParser) -> None:
    """Add the arguments of `dsecmod download`: sequence names or sets, OUT, the server, parallel transfers, a dry run,
    kept zips, and consent to restart a transfer the server cannot resume."""
    parser.add_argument("sequences", nargs="+", metavar="SEQ", help="DSEC sequence names or sets (see above)")
    parser.add_argument("--out", required=True, help="folder that gets one DSEC sequence folder per SEQ (created)")
    parser.add_argument(
        "--base-url",
        help="the server folder holding train/ and test/ (default: $DSECMOD_DSEC_URL, else the official DSEC server)",
    )
    parser.add_argument("--workers", type=int, default=4, help="parallel transfers (default: %(default)s)")
    parser.add_argument(
        "--dry-run",
        action="store_true",
        help="list every file with its size (HEAD requests only) and the total; fetch nothing",
    )
    parser.add_argument(
        "--keep-zips", action="store_true", help="keep the downloaded zips in OUT/<seq>/download/ after unpacking them"
    )
    parser.add_argument(
        "--allow-restart",
        action="store_true",
        help="where a server cannot resume (it ignores Range requests), fetch a partial file again "
        "from its start instead of stopping",
    )
    parser.add_argument("--quiet", action="store_true", help="no progress bar")


def main(args: argparse.Namespace) -> int:
    """Run `dsecmod download`: fetch, check and unpack every sequence's files (or only list them with `--dry-run`) and
    print a line per sequence; exit status 0, and a failed file is a DsecmodError (status 1) naming the first failure
    once every transfer has ended."""
    from dsecmod.download.catalog import base_url, resolve
    from dsecmod.download.remote import make_session
    from dsecmod.download.run import DownloadOptions, download, human, listing, plan
    from dsecmod.errors import DsecmodError
    from dsecmod.files import output_folder

    if args.workers < 1:
        raise DsecmodError(f"--workers {args.workers} is not a positive number", fix="e.g. --workers 4")
    options = DownloadOptions(
        base_url=base_url(args.base_url),
        workers=args.workers,
        keep_zips=args.keep_zips,
        allow_restart=args.allow_restart,
    )
    wanted = resolve(args.sequences)
    if args.dry_run:
        out = output_folder(args.out)
        print(f"dsecmod download: {len(wanted)} sequences from {options.base_url} (dry run: nothing is fetched)")
        print(listing(plan(wanted, out, options, make_session(options.workers), read_sizes=False), out))
        return 0
    started = time.perf_counter()
    results, failures = download(wanted, args.out, options, progress=not args.quiet)
    print(f"\ndsecmod download: {len(wanted)} sequences into {args.out}/ in {time.perf_counter() - started:.1f} s")
    for name, result in results.items():
        state = f"FAILED: {', '.join(result.failed)}" if result.failed else "complete"
        print(
            f"  {name:20} {result.files}/5 files  {human(result.size):>10}  fetched now {human(result.fetched):>10}"
            f"  {result.seconds:6.1f} s  {state}"
        )
    if failures:
        first = failures[0]
        more = f" ({len(failures) - 1} more failed, listed above)" if len(failures) > 1 else ""
        raise DsecmodError(first.problem + more, first.path, first.fix)
    print(f"next: dsecmod info {args.out}/{wanted[0].name}; dsecmod convert {args.out}/* --out converted")
    return 0
