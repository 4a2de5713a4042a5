"""COCO person annotations and OCHuman, read in their native formats.

- COCO (``instances_*.json``, ``person_keypoints_*.json`` and the COCO-format OCHuman files such
  as ``ochuman_coco_format_val_range_0.00_1.00.json``): ``images``, ``annotations`` with
  ``bbox`` = [x, y, width, height] and ``segmentation`` as polygons (list of flat x, y lists),
  uncompressed RLE (``counts`` a list) or compressed RLE (``counts`` a string), column-major.
- OCHuman's own ``ochuman.json``: ``images`` each holding its ``annotations`` with ``bbox`` =
  [x1, y1, x2, y2] and ``segms`` = {``outer``: polygons, ``inner``: polygons (holes)} or null.

Masks are visible (modal) masks and boxes the annotated boxes: neither dataset has amodal
annotation, so ``Sample.boxes`` holds the annotated box and ``amodal_masks`` is None.
Crowd annotations (``iscrowd = 1``) are kept as ignored people.
"""

from __future__ import annotations

import json
from pathlib import Path

import cv2
import numpy as np

from seeknet_core.errors import UserError
from seeknet_core.perception.datasets.common import Sample


def rle_string_to_counts(counts: str) -> np.ndarray:
    """Decode COCO's compressed RLE string into run lengths.

    The format (COCO ``maskApi.c``): each count is written in 5-bit groups, least significant
    first, as characters offset by 48; bit 0x20 says another group follows and bit 0x10 of the
    last group is the sign. From the third count on, the value stored is the difference to the
    count two places before.

    Args:
        counts: the ``counts`` string of a compressed RLE.

    Returns:
        ``(K,)`` int64 run lengths, alternating 0-runs and 1-runs, starting with 0s.
    """
    data = counts.encode("ascii")
    out: list[int] = []
    p = 0
    while p < len(data):
        value, shift, more = 0, 0, True
        while more:
            if p >= len(data):
                raise UserError("truncated compressed RLE string")
            c = data[p] - 48
            value |= (c & 0x1F) << shift
            more = bool(c & 0x20)
            p += 1
            shift += 5
            if not more and c & 0x10:
                value |= -1 << shift
        if len(out) > 2:
            value += out[-2]
        out.append(value)
    return np.asarray(out, dtype=np.int64)


def rle_to_mask(counts: np.ndarray | list[int], height: int, width: int) -> np.ndarray:
    """Expand run lengths (column-major, starting with 0s) into a ``(height, width)`` bool mask."""
    counts = np.asarray(counts, dtype=np.int64)
    if np.any(counts < 0) or counts.sum() != height * width:
        raise UserError(
            f"RLE counts sum to {int(counts.sum())}, expected height*width = {height * width}"
        )
    values = np.zeros(len(counts), dtype=bool)
    values[1::2] = True
    flat = np.repeat(values, counts)
    return flat.reshape(width, height).T.copy()


def polygons_to_mask(polygons: list[list[float]], height: int, width: int) -> np.ndarray:
    """Fill COCO polygons (flat [x0, y0, x1, y1, ...] lists, pixels) into a bool mask."""
    mask = np.zeros((height, width), np.uint8)
    pts = [
        np.round(np.asarray(p, np.float64).reshape(-1, 2)).astype(np.int32)
        for p in polygons
        if len(p) >= 6
    ]
    if pts:
        cv2.fillPoly(mask, pts, 1)
    return mask.astype(bool)


def segmentation_to_mask(segmentation, height: int, width: int) -> np.ndarray:
    """A COCO ``segmentation`` (polygons, uncompressed or compressed RLE) as a bool mask."""
    if isinstance(segmentation, list):
        return polygons_to_mask(segmentation, height, width)
    if isinstance(segmentation, dict) and "counts" in segmentation:
        h, w = segmentation.get("size", (height, width))
        counts = segmentation["counts"]
        if isinstance(counts, str):
            counts = rle_string_to_counts(counts)
        return rle_to_mask(counts, int(h), int(w))
    raise UserError(f"unknown segmentation format: {type(segmentation).__name__}")


def _read_image(path: Path) -> np.ndarray:
    bgr = cv2.imread(str(path), cv2.IMREAD_COLOR)
    if bgr is None:
        raise UserError(f"{path}: missing or unreadable image")
    return cv2.cvtColor(bgr, cv2.COLOR_BGR2RGB)


def _labels_from_masks(masks: list[np.ndarray], height: int, width: int) -> np.ndarray:
    """Person index + 1 per pixel; larger masks are painted first so smaller ones stay on top."""
    labels = np.zeros((height, width), np.uint16)
    for i in sorted(range(len(masks)), key=lambda j: -int(masks[j].sum())):
        labels[masks[i]] = i + 1
    return labels


class CocoPersons:
    """Person samples of a COCO-format or native OCHuman annotation file.

    Args:
        annotation_file: the JSON file.
        image_dir: folder of the images named by ``file_name``.

    Images without any person annotation are skipped. Samples are decoded on access.
    """

    def __init__(self, annotation_file: str | Path, image_dir: str | Path) -> None:
        self.annotation_file = Path(annotation_file)
        self.image_dir = Path(image_dir)
        if not self.annotation_file.is_file():
            raise UserError(f"{self.annotation_file}: no such annotation file")
        try:
            data = json.loads(self.annotation_file.read_text())
        except ValueError as exc:
            raise UserError(f"{self.annotation_file}: invalid JSON: {exc}") from exc
        if not isinstance(data, dict) or "images" not in data:
            raise UserError(f"{self.annotation_file}: no 'images' list (not COCO or OCHuman)")
        # (file_name, height, width, [(box xyxy, segmentation kind, segmentation, crowd)])
        self.entries: list[tuple[str, int, int, list[tuple[list[float], str, object, bool]]]] = []
        if data["images"] and "annotations" in data["images"][0]:
            self.format = "ochuman"
            for image in data["images"]:
                anns = [
                    (list(map(float, a["bbox"])), "ochuman", a.get("segms"), False)
                    for a in image["annotations"]
                    if a.get("bbox") is not None
                ]
                if anns:
                    self.entries.append(
                        (image["file_name"], int(image["height"]), int(image["width"]), anns)
                    )
        else:
            self.format = "coco"
            person_ids = {c["id"] for c in data.get("categories", []) if c["name"] == "person"}
            if not person_ids:
                raise UserError(f"{self.annotation_file}: no 'person' category")
            per_image: dict[int, list] = {}
            for a in data.get("annotations", []):
                if a["category_id"] not in person_ids:
                    continue
                x, y, w, h = map(float, a["bbox"])
                per_image.setdefault(a["image_id"], []).append(
                    ([x, y, x + w, y + h], "coco", a.get("segmentation"), bool(a.get("iscrowd")))
                )
            for image in data["images"]:
                if image["id"] in per_image:
                    self.entries.append(
                        (
                            image["file_name"],
                            int(image["height"]),
                            int(image["width"]),
                            per_image[image["id"]],
                        )
                    )

    def __len__(self) -> int:
        return len(self.entries)

    def __getitem__(self, index: int) -> Sample:
        file_name, height, width, anns = self.entries[index]
        image = _read_image(self.image_dir / file_name)
        if image.shape[:2] != (height, width):
            raise UserError(
                f"{file_name}: image is {image.shape[1]}x{image.shape[0]}, "
                f"annotation says {width}x{height}"
            )
        masks = []
        for _, kind, segm, _ in anns:
            if not segm:
                masks.append(np.zeros((height, width), bool))
            elif kind == "ochuman":
                mask = polygons_to_mask(segm.get("outer") or [], height, width)
                if segm.get("inner"):
                    mask &= ~polygons_to_mask(segm["inner"], height, width)
                masks.append(mask)
            else:
                masks.append(segmentation_to_mask(segm, height, width))
        boxes = np.asarray([a[0] for a in anns], np.float32).reshape(-1, 4)
        return Sample(
            image=image,
            boxes=boxes,
            instance_labels=_labels_from_masks(masks, height, width),
            amodal_masks=None,
            visible_fraction=np.full(len(anns), np.nan, np.float32),
            ignore=np.asarray([a[3] for a in anns], bool),
            source=file_name,
        )
