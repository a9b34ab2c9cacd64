"""labels/motion.py: the contrast-maximisation flow, the ego-motion fit, the decisions on a synthetic street, and
`dsecmod labels motion` / the two check rules built on it."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from dsecmod.dsec.sequence import Sequence
from dsecmod.labels.canonical import read_labels
from dsecmod.labels.check import check, load_check_config
from dsecmod.labels.collection import LabelSet, load_label_sets
from dsecmod.labels.motion import (
    DECISIONS,
    MotionConfig,
    _best_flow,
    _best_ground_motion,
    _Channels,
    _evidence,
    estimate_motion,
    fit_ego_motion,
    rotational_basis,
)


def moving_texture(flow: tuple[float, float], seed: int = 0) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Events of 60 texture points crossing a 64 px cell at `flow` px/s over 50 ms (pixel-rounded, as rectified)."""
    rng = np.random.default_rng(seed)
    points = rng.uniform(-100, 164, (60, 2))
    t = rng.uniform(-0.025, 0.025, 5000)
    k = rng.integers(0, 60, 5000)
    x, y = points[k, 0] + flow[0] * t, points[k, 1] + flow[1] * t
    inside = (x >= 0) & (x < 64) & (y >= 0) & (y < 64)
    return np.round(x[inside]), np.round(y[inside]), t[inside]


@pytest.mark.parametrize("flow", [(0.0, 0.0), (50.0, -20.0), (300.0, 100.0), (700.0, 400.0), (-900.0, 50.0)])
def test_contrast_maximisation_finds_the_flow(flow: tuple[float, float]) -> None:
    x, y, t = moving_texture(flow)
    ux, uy, coherence, nx, ny = _best_flow(x, y, t, 0.0, 0.0, 64.0, 64.0, 0.0, 0.0, 1200.0, 0.05)
    # pixel-rounded events over 50 ms resolve about 20 px/s (one pixel over the window)
    assert abs(ux - flow[0]) <= 25 and abs(uy - flow[1]) <= 25
    assert 0.0 <= coherence <= 1.0 and abs(np.hypot(nx, ny) - 1) < 1e-6


def test_ego_motion_fit_recovers_rotation_and_depths() -> None:
    rng = np.random.default_rng(1)
    focal, cx, cy = 569.0, 333.0, 222.0
    xy = np.stack([rng.uniform(0, 640, 60), rng.uniform(0, 480, 60)], axis=1)
    # a car translates along its heading: the foe is the principal point; it yaws, pitches a little and barely rolls
    omega, foe = np.array([0.01, -0.15, 0.0]), np.array([cx, cy])
    rho = rng.uniform(0.1, 2.0, 60)  # inverse times to contact: any depths
    flow = np.einsum("nij,j->ni", rotational_basis(xy[:, 0], xy[:, 1], focal, cx, cy), omega)
    flow += rho[:, None] * (xy - foe) + rng.normal(0, 3, (60, 2))
    flow[:6] = rng.uniform(-300, 300, (6, 2))  # a tenth are outliers (a moving object's cells)
    fitted_omega, fitted_rho = fit_ego_motion(xy, flow, np.ones(60), focal, cx, cy, foe, tilt_prior_cells=10.0)
    assert np.allclose(fitted_omega, omega, atol=0.01)  # 0.01 rad/s: 6 px/s of flow, under the flow floor
    assert np.median(np.abs(fitted_rho[6:] - rho[6:])) < 0.05


@pytest.mark.parametrize(("k", "pitch_error"), [(0.0, 0.0), (2.5, 0.04), (7.0, -0.06), (12.0, 0.02)])
def test_ground_motion_is_the_k_and_pitch_that_sharpen_the_road(k: float, pitch_error: float) -> None:
    """Texture points on a flat road, seen from a camera driving at k = speed / height, yawing and pitching, with
    the pitch rate given off by `pitch_error`: the search finds k (to 3 %, or 0.2 /s) and the pitch correction (to
    5 mrad/s where the road moves), and gains sharpness over no motion when the road moves."""
    rng = np.random.default_rng(2)
    focal, cx, cy = 560.0, 320.0, 240.0
    points = np.stack([rng.uniform(0, 640, 400), rng.uniform(cy + 35, 480, 400)], axis=1)
    omega = np.array([0.03, 0.05, 0.0])
    t = rng.uniform(-0.025, 0.025, 30000)
    which = rng.integers(0, 400, 30000)
    start = points[which]
    flow = np.einsum("nij,j->ni", rotational_basis(start[:, 0], start[:, 1], focal, cx, cy), omega)
    flow += (k * (start[:, 1] - cy) / focal)[:, None] * (start - [cx, cy])
    xy = start + flow * t[:, None]
    keep = (xy[:, 0] >= 0) & (xy[:, 0] < 640) & (xy[:, 1] > cy + 30) & (xy[:, 1] < 480)
    x, y, t = xy[keep, 0], xy[keep, 1], t[keep]
    basis = rotational_basis(x, y, focal, cx, cy)
    rotation = basis @ (omega - [pitch_error, 0.0, 0.0])
    found, correction, gain = _best_ground_motion(
        x,
        y,
        t,
        rotation[:, 0].copy(),
        rotation[:, 1].copy(),
        basis[:, 0, 0].copy(),
        basis[:, 1, 0].copy(),
        cy,
        focal,
        cx,
        cy,
        20.0,
        0.1,
    )
    assert abs(found - k) <= max(0.03 * k, 0.2)
    assert abs(correction - pitch_error) <= 0.005
    assert gain >= 1.0 and (k == 0.0 or gain > 1.2)


def test_evidence_adds_up_over_a_track_but_not_past_the_systematic_error() -> None:
    """A constant residual of one random sigma per frame: its z grows as the square root of the independent
    frames, until the systematic error of the prediction caps it."""
    config = MotionConfig()
    n = 200
    residual = np.zeros((n, 3))
    residual[:, 0] = 10.0
    channels = _Channels(
        residual,
        np.full((n, 3), 10.0),
        np.tile([1.0, 0.0, 0.0], (n, 1)),
        (config.flow_frames_per_sample, config.flow_frames_per_sample, config.growth_frames_per_sample),
    )
    z = [_evidence(channels, np.arange(m))[1][0] for m in (4, 16, 64, 200)]
    assert z[0] == pytest.approx(10 / np.hypot(10, 1))
    assert z[1] == pytest.approx(10 / np.hypot(10 / 2, 1))
    assert z[0] < z[1] < z[2] < z[3] < 10.0  # capped by the systematic 1.0
    score, _, frames = _evidence(channels, np.arange(16))
    assert frames == 16 and score == pytest.approx(np.hypot(z[1], 0.0))


def test_decisions_on_a_synthetic_street(synth_day: Path) -> None:
    table, _ = read_labels(synth_day)
    given = table.copy()
    given["moving"] = 1  # as DSEC-Detection tracks come
    result = estimate_motion(Sequence(synth_day), given)
    assert len(result.table) == len(table) and set(np.unique(result.table["moving"])) <= {0, 1}
    assert sorted(t.track_id for t in result.tracks) == sorted(np.unique(table["track_id"]).tolist())
    assert {t.decision for t in result.tracks} <= set(DECISIONS)
    assert all(0.0 <= t.confidence <= 1.0 and t.why for t in result.tracks)
    decided = [t for t in result.tracks if t.decision != "uncertain"]
    truth = {int(tid): table["moving"][table["track_id"] == tid].mean() >= 0.5 for tid in np.unique(table["track_id"])}
    right = [t.decision == ("moving" if truth[t.track_id] else "static") for t in decided]
    assert decided and np.mean(right) >= 0.6, [(t.track_id, t.cls, t.decision, truth[t.track_id]) for t in decided]
    assert np.isfinite(result.speed_per_height).all()


def test_check_flags_a_flipped_moving_flag(synth_day: Path) -> None:
    """Flip the flag of every track the estimator decides: each must come back as the rule of its direction."""
    ((name, label_set),) = load_label_sets(synth_day).items()
    tracks = estimate_motion(Sequence(synth_day), label_set.table).tracks
    flipped = label_set.table.copy()
    expected = {}
    for t in tracks:
        if t.decision == "uncertain":
            continue
        rows = flipped["track_id"] == t.track_id
        flipped["moving"][rows] = 0 if t.decision == "moving" else 1
        expected[t.track_id] = "static-looks-moving" if t.decision == "moving" else "moving-looks-static"
    findings = check({name: LabelSet(name, flipped, label_set.meta)}, load_check_config(), {name: Sequence(synth_day)})
    found = {f.track_id: f.code for f in findings if f.code in ("moving-looks-static", "static-looks-moving")}
    assert expected and found == expected
    assert all("score" in f.message for f in findings if f.code.endswith("looks-moving"))


def test_labels_motion_command(synth_day: Path, tmp_path: Path) -> None:
    run = [sys.executable, "-m", "dsecmod", "labels", "motion", str(synth_day), "--sequence", str(synth_day), "--quiet"]
    done = subprocess.run(
        [*run, "--out", str(tmp_path / "mod"), "--json", str(tmp_path / "motion.json")], capture_output=True, text=True
    )
    assert done.returncode == 0, done.stderr
    table, meta = read_labels(tmp_path / "mod" / "synth_day")
    assert len(table) == len(read_labels(synth_day)[0]) and meta is not None and "labels motion" in meta.source
    report = json.loads((tmp_path / "motion.json").read_text())
    assert report["report"] == "dsecmod labels motion" and {t["decision"] for t in report["tracks"]} <= set(DECISIONS)
    assert "decision" in done.stdout and "wrote" in done.stdout
    dropped = subprocess.run([*run, "--out", str(tmp_path / "moving"), "--drop-static"], capture_output=True, text=True)
    assert dropped.returncode == 0, dropped.stderr
    moving_only, _ = read_labels(tmp_path / "moving" / "synth_day")
    assert (moving_only["moving"] == 1).all() and len(moving_only) == int(table["moving"].sum())
    again = subprocess.run([*run, "--out", str(tmp_path / "mod")], capture_output=True, text=True)
    assert again.returncode == 1 and "Traceback" not in again.stderr and "--overwrite" in again.stderr
    into_input = subprocess.run([*run, "--out", str(synth_day.parent), "--overwrite"], capture_output=True, text=True)
    assert into_input.returncode == 1 and "never replaces its input" in into_input.stderr
