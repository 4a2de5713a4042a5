"""Association cues on hand-built images: soft-binned colour histograms, masks, relabelling."""

import cv2
import numpy as np
import pytest

from seeknet_core.tracking.association import (
    ColourHistograms,
    FrameMasks,
    bhattacharyya_matrix,
    shifted_mask_iou,
    soft_binning,
)
from seeknet_core.tracking.tracker import relabel


def hsv_patch(hue: int, saturation: int = 200, value: int = 200, shape=(20, 10)) -> np.ndarray:
    """An RGB patch of one OpenCV HSV colour (hue 0-179)."""
    hsv = np.zeros((*shape, 3), np.uint8)
    hsv[...] = (hue, saturation, value)
    return cv2.cvtColor(hsv, cv2.COLOR_HSV2RGB)


def test_soft_binning_spreads_each_fine_bin_over_its_two_nearest_coarse_bins():
    hue = soft_binning(8, 2, circular=True)
    np.testing.assert_allclose(hue.sum(axis=1), 1.0)
    # Fine bin 0 (centre 1/16 of the range) lies below coarse centre 0 (1/4): it wraps to bin 1.
    np.testing.assert_allclose(hue[0], [0.625, 0.375])
    np.testing.assert_allclose(hue[2], [0.875, 0.125])
    saturation = soft_binning(8, 2, circular=False)
    np.testing.assert_allclose(saturation.sum(axis=1), 1.0)
    np.testing.assert_allclose(saturation[0], [1.0, 0.0])  # no wrap: stays in the end bin
    np.testing.assert_allclose(saturation[7], [0.0, 1.0])


def test_histograms_count_each_label_and_sum_to_one():
    image = np.concatenate([hsv_patch(10), hsv_patch(90), hsv_patch(150)], axis=1)
    labels = np.zeros(image.shape[:2], np.uint16)
    labels[:, :10], labels[:, 10:20] = 1, 2  # the third patch is background
    labels[:5, :10] = 0
    histograms, pixels = ColourHistograms((16, 8))(image, labels, np.array([2, 1, 5]))
    assert list(pixels) == [200, 150, 0]
    np.testing.assert_allclose(histograms.sum(axis=1), [1.0, 1.0, 0.0])
    distance = bhattacharyya_matrix(histograms[:2], histograms[:2])
    assert distance[0, 1] > 0.9  # green and orange share nothing
    with pytest.raises(ValueError, match=">= 1"):
        ColourHistograms((16, 8))(image, labels, np.array([0]))


def test_labels_above_255_give_the_same_histograms():
    image = np.concatenate([hsv_patch(10), hsv_patch(90)], axis=1)
    labels = np.zeros(image.shape[:2], np.uint16)
    labels[:, :10], labels[:, 10:] = 1, 2
    small = ColourHistograms((16, 8))(image, labels, np.array([1, 2]))
    wide = (labels + 300 * (labels > 0)).astype(np.uint16)
    large = ColourHistograms((16, 8))(image, wide, np.array([301, 302]))
    np.testing.assert_allclose(small[0], large[0])
    np.testing.assert_array_equal(small[1], large[1])


def test_a_colour_on_a_bin_boundary_does_not_flip_between_bins():
    # OpenCV hue 10 and 13 fall either side of the first 16-bin boundary (11.25): hard bins
    # put them in different bins (distance 1); the soft-binned histograms stay close, the way
    # one person's shaded cloth does from frame to frame, while another colour stays far.
    histograms = ColourHistograms((16, 8))
    labels = np.ones((20, 10), np.uint16)
    a, _ = histograms(hsv_patch(10), labels, np.array([1]))
    b, _ = histograms(hsv_patch(13), labels, np.array([1]))
    c, _ = histograms(hsv_patch(40), labels, np.array([1]))
    assert bhattacharyya_matrix(a, b)[0, 0] < 0.35
    assert bhattacharyya_matrix(a, c)[0, 0] > 0.9
    hard = [
        cv2.calcHist([cv2.cvtColor(hsv_patch(h), cv2.COLOR_RGB2HSV)], [0], None, [16], [0, 180])
        for h in (10, 13)
    ]
    assert np.argmax(hard[0]) != np.argmax(hard[1])


def test_frame_masks_cut_each_mask_inside_its_box_on_first_use():
    labels = np.zeros((10, 12), np.uint16)
    labels[2:6, 3:7] = 1
    labels[6:9, 6:10] = 2  # its box overlaps the first one's pixels
    boxes = np.array([[3.0, 2.0, 7.0, 6.0], [5.5, 4.2, 10.0, 9.0], [0.0, 0.0, 2.0, 2.0]])
    masks = FrameMasks.from_labels(labels, boxes, np.array([1, 2, 3]))
    first = masks.crop(0)
    assert (first.x0, first.y0, first.area) == (3, 2, 16)
    assert masks.crop(0) is first  # cut once
    second = masks.crop(1)
    assert (second.x0, second.y0, second.mask.shape, second.area) == (5, 4, (5, 5), 12)
    np.testing.assert_array_equal(second.mask, labels[4:9, 5:10] == 2)
    assert masks.crop(2) is None  # no pixel of label 3
    stack = np.stack([labels == 1, labels == 2])
    from_stack = FrameMasks.from_stack(stack, boxes[:2], np.array([0, 1]))
    np.testing.assert_array_equal(from_stack.crop(1).mask, second.mask)
    # The first mask moved by (1, 1) pixels covers 2 of the second's 12 pixels: IoU 2 / 26.
    assert shifted_mask_iou(first, (1, 1), second) == pytest.approx(2 / 26)
    assert shifted_mask_iou(first, (3, 4), second) == pytest.approx(12 / 16)


def test_relabel_gives_the_same_image_on_both_look_up_paths():
    rng = np.random.default_rng(3)
    labels = rng.integers(0, 12, (30, 40)).astype(np.uint16)
    indices = np.arange(9)  # labels 10 and 11 belong to no detection
    pairs = [(500, 0), (3, 4), (70000 % 65536, 8)]
    out = relabel(labels, indices, pairs)  # every label < 256: the 8-bit table path
    labels_wide = labels.copy()
    labels_wide[0, 0] = 300  # forces np.take; an unknown label becomes 0 as well
    wide = relabel(labels_wide, indices, pairs)
    np.testing.assert_array_equal(out[1:], wide[1:])
    assert wide[0, 0] == 0
    expected = np.zeros(12, np.uint16)
    expected[[1, 5, 9]] = [500, 3, 70000 % 65536]
    np.testing.assert_array_equal(out, expected[labels])
