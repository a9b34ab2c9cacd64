"""`dsecmod align`: warp a rectified RGB frame into the event camera."""

from __future__ import annotations

import argparse

from dsecmod.geometry.targets import INTERPOLATION_NAMES, TARGETS

SUMMARY = "warp a rectified RGB frame into the event camera"
DESCRIPTION = """\
Warp a rectified 1440x1080 DSEC RGB frame into the 640x480 event camera with the calibration's
infinite-depth homography: into the rectified event frame (default) or into the distorted sensor frame
that DSEC-Detection labels live in (through rectify_map.h5, or the map rebuilt from the calibration).

example: dsecmod align images/left/rectified/000000.png --calib calibration/cam_to_cam.yaml \\
           --target distorted --out frame0_distorted.png"""


def configure(parser: argparse.ArgumentParser) -> None:
    """Add the arguments of `dsecmod align`: the rectified RGB frame, the calibration, the target frame (and its rectify
    map), the interpolation and the output PNG."""
    parser.add_argument("image", metavar="IMAGE", help="a rectified left RGB frame (images/left/rectified/*.png)")
    parser.add_argument("--calib", required=True, metavar="cam_to_cam.yaml", help="the sequence's calibration")
    parser.add_argument(
        "--rectify-map",
        metavar="rectify_map.h5",
        help="events/left/rectify_map.h5 for the distorted target; rebuilt from --calib without it",
    )
    parser.add_argument(
        "--target",
        choices=TARGETS,
        default="rectified",
        help="rectified event frame (camRect0) or distorted sensor frame (cam0, where "
        "DSEC-Detection labels live) (default: %(default)s)",
    )
    parser.add_argument(
        "--interpolation",
        choices=("auto", *INTERPOLATION_NAMES),
        default="auto",
        help="auto: linear into the rectified frame (as cv2.warpPerspective), cubic into the distorted "
        "one (reproduces DSEC-Detection's published frames) (default: %(default)s)",
    )
    parser.add_argument("--out", required=True, metavar="OUT.png", help="the warped 640x480 PNG to write")


def main(args: argparse.Namespace) -> int:
    """Run `dsecmod align`: warp the frame into the target event frame, write it as a PNG and print the homography's
    summary; exit status 0 (a frame or rectify map of the wrong size is a DsecmodError, status 1)."""
    from dsecmod.dsec.calibration import read_calibration
    from dsecmod.dsec.images import read_rgb, write_rgb_png
    from dsecmod.dsec.rectify import RectifyMap
    from dsecmod.errors import DsecmodError
    from dsecmod.geometry.align import RgbAligner
    from dsecmod.geometry.homography import homography_summary

    calib = read_calibration(args.calib)
    rectify_map = None
    if args.target == "distorted" and args.rectify_map is not None:
        rectify_map = RectifyMap.from_h5(args.rectify_map)
        sensor = calib.cameras["cam0"].resolution
        if (rectify_map.width, rectify_map.height) != sensor:
            raise DsecmodError(
                f"rectify map is {rectify_map.width}x{rectify_map.height}, but cam0 of {args.calib} is "
                f"{sensor[0]}x{sensor[1]}",
                args.rectify_map,
                "use events/left/rectify_map.h5 of the same sequence as the calibration",
            )
    aligner = RgbAligner.create(calib, args.target, rectify_map, args.interpolation)
    rgb = read_rgb(args.image)
    w, h = aligner.rgb_size
    if rgb.shape[:2] != (h, w):
        raise DsecmodError(
            f"image is {rgb.shape[1]}x{rgb.shape[0]}, expected a {w}x{h} rectified RGB frame",
            args.image,
            "pass a frame from images/left/rectified/ of a DSEC sequence",
        )
    write_rgb_png(args.out, aligner.warp(rgb))
    print(
        f"aligned {args.image} -> {args.out}: target {args.target} {aligner.size[0]}x{aligner.size[1]}, "
        f"{args.interpolation}; {homography_summary(aligner.homography, (w, h))}"
    )
    return 0
