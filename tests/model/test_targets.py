"""Targets: encoding ground truth and decoding the targets gives the boxes back; the Gaussian and the resize."""

from __future__ import annotations

import numpy as np
import pytest
import torch

from dsecmod.errors import DsecmodError
from dsecmod.model.config import ModelConfig
from dsecmod.model.decode import decode, tubelets_to_original
from dsecmod.model.inputs import (
    EVENT_LEVELS,
    InputNormalisation,
    InputTransform,
    normalise_events,
    normalise_rgb,
    quantise_events,
)
from dsecmod.model.registry import build_model
from dsecmod.model.targets import draw_gaussian, encode_targets, gaussian_radius


def targets_as_outputs(targets: dict[str, np.ndarray], config: ModelConfig) -> dict[str, torch.Tensor]:
    """What a perfect network would output: heatmap logits of the target, mov/wh written at the objects' cells."""
    h, w = config.output_size
    hm = torch.from_numpy(targets["hm"]).clamp(1e-6, 1 - 1e-6)
    dense = {}
    for key in ("mov", "wh"):
        flat = torch.zeros(2 * config.K, h * w)
        valid = targets["mask"] > 0
        flat[:, targets["index"][valid]] = torch.from_numpy(targets[key][valid]).T
        dense[key] = flat.reshape(1, 2 * config.K, h, w)
    return {"hm": torch.logit(hm)[None], **dense}


@pytest.mark.parametrize("seed", range(5))
def test_encode_then_decode_returns_the_boxes(seed: int, clip_factory, tiny: ModelConfig) -> None:
    config = ModelConfig(input_size=(288, 288), taxonomy="dsec-mod", max_objects=8)
    _, clip_boxes = clip_factory
    rng = np.random.default_rng(seed)
    boxes = clip_boxes(rng, config, 4) * 1.0
    classes = rng.integers(0, 8, len(boxes))
    targets = encode_targets(boxes, classes, config)
    assert targets["mask"].sum() == 4 and targets["hm"].max() == 1.0
    tubelets = decode(targets_as_outputs(targets, config), config.down_ratio)[0]
    found = tubelets[tubelets[:, -2] > 0.999]
    assert len(found) == len(boxes)
    for box, cls in zip(boxes, classes):
        match = found[np.abs(found[:, :-2] - box.reshape(-1)).max(axis=1) < 1.0]
        assert len(match) == 1 and match[0, -1] == cls


def test_gaussian_peak_radius_and_borders() -> None:
    assert gaussian_radius(100, 100) == pytest.approx(27.33, abs=0.01)  # CenterNet's radius for a 100 px square
    assert gaussian_radius(10, 40) < gaussian_radius(20, 40) < gaussian_radius(40, 40)
    hm = np.zeros((10, 12), np.float32)
    draw_gaussian(hm, (0, 9), 3)  # a corner: clipped, no error
    assert hm[9, 0] == 1.0 and hm[9, 1] < 1.0 and hm[:5].max() == 0
    draw_gaussian(hm, (6, 4), 2)
    assert hm[4, 6] == 1.0 and hm[4, 4] > 0 and hm[4, 3] == 0  # radius 2 reaches 2 cells


def test_movement_is_relative_to_the_key_frame_cell(tiny: ModelConfig) -> None:
    boxes = np.array([[[8, 8, 24, 24], [12, 8, 28, 24], [16, 8, 32, 24]]], np.float64)  # key = frame 1
    t = encode_targets(boxes, np.zeros(1, np.int64), tiny)
    assert t["index"][0] == 4 * 16 + 5  # key centre (20, 16) / 4 = (5, 4)
    assert t["mov"][0].tolist() == [-1, 0, 0, 0, 1, 0] and t["wh"][0].tolist() == [4] * 6


def test_a_clip_without_objects(tiny: ModelConfig) -> None:
    from dsecmod.model.loss import moc_loss

    t = encode_targets(np.zeros((0, 3, 4)), np.zeros(0, np.int64), tiny)
    assert t["hm"].max() == 0 and t["mask"].sum() == 0
    batch = {k: torch.from_numpy(v)[None] for k, v in t.items()}
    h, w = tiny.output_size
    outputs = {"hm": torch.zeros(1, 1, h, w), "mov": torch.ones(1, 6, h, w), "wh": torch.ones(1, 6, h, w)}
    losses = moc_loss(outputs, batch)
    assert losses["mov"] == 0 and losses["wh"] == 0 and 0 < float(losses["hm"]) < 1e4


def test_too_many_objects_or_wrong_shape_is_a_clear_error(tiny: ModelConfig) -> None:
    boxes = np.tile(np.array([10, 10, 20, 20], np.float64), (5, 3, 1))
    with pytest.raises(DsecmodError, match="exceed max_objects 4"):
        encode_targets(boxes, np.zeros(5, np.int64), tiny)
    with pytest.raises(DsecmodError, match=r"boxes \(n, 3, 4\)"):
        encode_targets(boxes[:, :2], np.zeros(5, np.int64), tiny)
    with pytest.raises(DsecmodError, match=r"boxes \(n, 3, 4\)"):
        encode_targets(boxes[0], np.zeros(3, np.int64), tiny)


def test_resize_transform_round_trips_tubelets() -> None:
    transform = InputTransform.resize((480, 640), (288, 288))
    boxes = np.array([[100.0, 50.0, 300.0, 470.0]])
    assert np.allclose(transform.to_input(boxes), [[45, 30, 135, 282]])
    tubelets = np.array([[45, 30, 135, 282] * 3 + [0.9, 2]], np.float32)
    back = tubelets_to_original(tubelets, transform, (480, 640))
    assert np.allclose(back[0, :12], [100, 50, 300, 470] * 3) and back[0, 12] == np.float32(0.9) and back[0, 13] == 2
    outside = tubelets_to_original(np.array([[-9, -9, 300, 300] * 3 + [0.5, 0]], np.float32), transform, (480, 640))
    assert np.allclose(outside[0, :4], [0, 0, 639, 479])


def test_input_normalisation() -> None:
    rgb = np.full((3, 2, 2), 255, np.uint8)
    assert np.allclose(normalise_rgb(rgb)[:, 0, 0], [(1 - 0.408) / 0.289, (1 - 0.447) / 0.274, (1 - 0.470) / 0.278])
    counts = np.array([0, 1, 255, 1000])
    out = normalise_events(counts)
    assert out.dtype == np.float32 and out[0] == 0 and out[2] == pytest.approx(1) and out[3] == pytest.approx(1)
    assert 0.1 < out[1] < 0.15


def test_event_levels_and_the_network_normalisation(tiny: ModelConfig) -> None:
    counts = np.arange(300)
    assert np.array_equal(quantise_events(counts), np.round(255 * normalise_events(counts)).astype(np.uint8))
    assert quantise_events(np.array([0.0, 0.3, 1.0, 254.99, 1e6], np.float32)).tolist() == [0, 12, 32, 255, 255]
    assert np.all(np.diff(EVENT_LEVELS.astype(int)) >= 0)
    rng = np.random.default_rng(0)
    rgb = rng.integers(0, 256, (2, 3, 3, 8, 8), dtype=np.uint8)
    levels = rng.integers(0, 256, (2, 3, 3, 2, 8, 8), dtype=np.uint8)
    net_rgb, net_events = InputNormalisation()(torch.from_numpy(rgb), torch.from_numpy(levels))
    assert net_rgb.dtype == net_events.dtype == torch.float32
    np.testing.assert_allclose(net_rgb.numpy(), normalise_rgb(rgb), rtol=1e-6, atol=1e-6)
    np.testing.assert_allclose(net_events.numpy(), levels / 255, rtol=1e-6)
    floats = torch.randn(2, 3, 8, 8)
    assert InputNormalisation()(floats, None)[0] is floats  # already normalised: unchanged
    model = build_model("renet", tiny).eval()
    h, w = tiny.input_size
    rgb = torch.from_numpy(rng.integers(0, 256, (1, tiny.K, 3, h, w), dtype=np.uint8))
    events = torch.from_numpy(rng.integers(0, 256, (1, tiny.K, 3, 2, h, w), dtype=np.uint8))
    with torch.no_grad():
        raw = model(rgb, events)["hm"]
        normalised = model(*model.normalise(rgb, events))["hm"]  # the float inputs it turns the uint8 into
    torch.testing.assert_close(raw, normalised, rtol=0, atol=0)
    assert "normalise.rgb_shift" not in model.state_dict()  # checkpoints are unchanged


def test_decoded_tubelets_become_evaluation_records(tmp_path, tiny: ModelConfig, tiny_batch) -> None:
    from dsecmod.evaluation.predictions import check_predictions, read_tubelets_csv, write_tubelets_csv
    from dsecmod.labels.taxonomy import load_taxonomy
    from dsecmod.model.records import tubelet_records
    from dsecmod.model.registry import build_model

    torch.manual_seed(0)
    model = build_model("renet", tiny).eval()
    with torch.no_grad():
        tubelets = decode(model(tiny_batch["rgb"], tiny_batch["events"]), tiny.down_ratio, top=5)[0]
    original = tubelets_to_original(tubelets, InputTransform.resize((480, 640), tiny.input_size), (480, 640))
    table = tubelet_records(original, "synth_day", 12, load_taxonomy(tiny.taxonomy).classes)
    check_predictions(table)  # untrained sizes are clamped: no inverted box
    back = read_tubelets_csv(write_tubelets_csv(tmp_path / "t.csv", table))
    assert len(back) == 5 and (back["start_frame"] == 12).all() and set(back["class"]) == {"Moving"}
    assert np.allclose(back["boxes"], original[:, :12].reshape(5, 3, 4), atol=0.01)
    assert np.allclose(back["score"], original[:, 12])
