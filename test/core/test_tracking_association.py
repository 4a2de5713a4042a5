"""Association cues on hand-built images: soft-binned colour histograms, masks, relabelling."""

import cv2
import numba
import numpy as np
import pytest

from seeknet_core.tracking.association import (
    _HUE_DIVISOR,
    _SATURATION_DIVISOR,
    ColourHistograms,
    FrameMasks,
    _hue_saturation,
    bhattacharyya_matrix,
    shifted_mask_iou,
    soft_binning,
    uniform_bins,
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


def test_sparse_label_values_are_counted_in_a_table_sized_by_the_detections():
    # Another encoder's indices may be sparse or beyond 16 bits; the counts must not be sized
    # by the largest value (2**32 - 1 labels of 8 KB each raised MemoryError).
    image = np.concatenate([hsv_patch(10), hsv_patch(90)], axis=1)
    labels = np.zeros(image.shape[:2], np.uint16)
    labels[:, :10], labels[:, 10:] = 1, 2
    small = ColourHistograms((16, 8))(image, labels, np.array([1, 2, 3]))
    sparse = np.zeros_like(labels)
    sparse[labels == 1], sparse[labels == 2] = 65535, 40000
    values = np.array([65535, 80000, 2**32 - 1, 40000])
    histograms, pixels = ColourHistograms((16, 8))(image, sparse, values)
    assert list(pixels) == [200, 0, 0, 200]
    np.testing.assert_allclose(histograms[0], small[0][0])
    np.testing.assert_allclose(histograms[3], small[0][1])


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


def test_relabel_sets_each_listed_detection_to_its_track_id_and_the_rest_to_zero():
    rng = np.random.default_rng(3)
    labels = rng.integers(0, 12, (30, 40)).astype(np.uint16)
    labels[0, 0] = 300  # a label beyond every detection's, like 10 and 11: becomes 0
    indices = np.arange(9)  # labels 10 and 11 belong to no detection
    pairs = [(500, 0), (3, 4), (70000 % 65536, 8)]
    out = relabel(labels, indices, pairs)
    expected = np.zeros(301, np.uint16)
    expected[[1, 5, 9]] = [500, 3, 70000 % 65536]
    np.testing.assert_array_equal(out, expected[labels])
    assert out.dtype == np.uint16


@numba.njit
def hue_saturation_image(rgb):
    out = np.empty((rgb.shape[0], rgb.shape[1], 2), np.uint8)
    for y in range(rgb.shape[0]):
        for x in range(rgb.shape[1]):
            r, g, b = rgb[y, x, 0], rgb[y, x, 1], rgb[y, x, 2]
            hue, saturation = _hue_saturation(
                np.int32(r), np.int32(g), np.int32(b), _SATURATION_DIVISOR, _HUE_DIVISOR
            )
            out[y, x, 0], out[y, x, 1] = hue, saturation
    return out


def test_hue_and_saturation_are_opencvs_for_every_8_bit_colour():
    every = np.arange(1 << 24, dtype=np.uint32)
    rgb = np.stack([every >> 16, (every >> 8) & 255, every & 255], axis=-1).astype(np.uint8)
    rgb = rgb.reshape(4096, 4096, 3)
    np.testing.assert_array_equal(
        hue_saturation_image(rgb), cv2.cvtColor(rgb, cv2.COLOR_RGB2HSV)[..., :2]
    )


def test_uniform_bins_are_calchists():
    ramp = np.arange(256, dtype=np.uint8)[None]
    for count, (low, high) in ((64, (0, 180)), (32, (0, 256)), (7, (3, 250))):
        bins = uniform_bins(count, low, high)
        for value in range(256):
            counted = cv2.calcHist([ramp[:, value : value + 1]], [0], None, [count], [low, high])
            expected = int(np.argmax(counted)) if counted.sum() else -1
            assert bins[value] == expected, (count, value)


def test_histograms_are_those_of_opencvs_hsv_and_calchist():
    # The compiled pass against the two OpenCV calls it replaces, on random images of odd
    # sizes (pixels that do not fill a 4-pixel word), strided views and labels above 255.
    rng = np.random.default_rng(5)
    histograms = ColourHistograms((16, 8))
    fine = (4 * 16, 4 * 8)
    for trial in range(60):
        height, width = rng.integers(1, 40, 2)
        rgb = rng.integers(0, 256, (height, 2 * width, 3), dtype=np.uint8)[:, ::2]
        labels = rng.integers(1, 6, (height, width)) * (rng.random((height, width)) < 0.4)
        values = np.array([1, 3, 4, 5]) if trial % 2 else np.array([4, 1, 2])
        if trial % 5 == 0:
            labels[labels == 3] = 300
            values = np.array([300, 1])
        labels = labels.astype(np.uint16)
        hsv = cv2.cvtColor(np.ascontiguousarray(rgb), cv2.COLOR_RGB2HSV)
        expected = np.stack([
            cv2.calcHist([hsv], [0, 1], (labels == v).view(np.uint8), list(fine), [0, 180, 0, 256])
            for v in values
        ])  # fmt: skip
        coarse = histograms._hue @ (expected @ histograms._saturation)
        counts = coarse.reshape(len(values), -1).sum(axis=1)
        got, pixels = histograms(rgb, labels, values)
        np.testing.assert_array_equal(pixels, [np.count_nonzero(labels == v) for v in values])
        np.testing.assert_allclose(
            got, coarse.reshape(len(values), -1) / np.maximum(counts, 1.0)[:, None], atol=1e-7
        )
