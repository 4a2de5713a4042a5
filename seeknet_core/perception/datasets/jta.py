"""JTA (Joint Track Auto, Fabbri et al. 2018) in its native per-sequence joint arrays.

Each ``annotations/<split>/seq_<n>.json`` is one JSON array of rows
``[frame, person_id, joint_type, x2D, y2D, x3D, y3D, z3D, occluded, self_occluded]``
(22 joints per person, frames numbered from 1, full-HD pixels); the frames extracted from
``videos/<split>/seq_<n>.mp4`` are ``<frames_dir>/<frame>.jpg``.

JTA has no masks: ``Sample.instance_labels`` is None, so the semantic and offset losses are
masked out for these samples. The amodal box is the extent of all 22 joints (occluded ones
included, so it covers the hidden part of the body), padded by ``pad`` of its height on every
side because joints lie inside the silhouette (the head joint is below the top of the head, the
ankles above the soles). The visible fraction is estimated as the fraction of joints not
occluded by another object.
"""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np

from seeknet_core.errors import UserError
from seeknet_core.perception.datasets.coco import _read_image
from seeknet_core.perception.datasets.common import Sample

JTA_COLUMNS = (
    "frame", "person_id", "joint_type", "x2d", "y2d", "x3d", "y3d", "z3d", "occluded",
    "self_occluded",
)  # fmt: skip
JTA_JOINTS = 22


def jta_boxes(rows: np.ndarray, pad: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Amodal boxes and visible fractions of the people in one frame's joint rows.

    Args:
        rows: ``(R, 10)`` JTA rows of a single frame.
        pad: padding on every side as a fraction of the joint extent's height.

    Returns:
        person ids ``(G,)`` int64, boxes ``(G, 4)`` float32 pixels, visible fractions ``(G,)``.
    """
    ids = np.unique(rows[:, 1]).astype(np.int64)
    boxes = np.zeros((len(ids), 4), np.float32)
    visible = np.zeros(len(ids), np.float32)
    for i, pid in enumerate(ids):
        joints = rows[rows[:, 1] == pid]
        x, y = joints[:, 3], joints[:, 4]
        height = max(float(y.max() - y.min()), 1.0)
        margin = pad * height
        boxes[i] = (x.min() - margin, y.min() - margin, x.max() + margin, y.max() + margin)
        visible[i] = float(np.mean(joints[:, 8] == 0))
    return ids, boxes, visible


class JtaSequence:
    """The frames of one JTA sequence as samples (boxes only, no masks).

    Args:
        annotation_file: ``seq_<n>.json``.
        frames_dir: folder holding ``<frame>.jpg``.
        pad: box padding as a fraction of the joint extent's height (default 0.08: the head
            joint to the crown and ankle to sole are each about 6-10 % of body height).
        min_visible_joints: people with fewer visible joints are ignored.
    """

    def __init__(
        self,
        annotation_file: str | Path,
        frames_dir: str | Path,
        pad: float = 0.08,
        min_visible_joints: int = 3,
    ) -> None:
        self.annotation_file = Path(annotation_file)
        self.frames_dir = Path(frames_dir)
        self.pad = pad
        self.min_visible_joints = min_visible_joints
        if not self.annotation_file.is_file():
            raise UserError(f"{self.annotation_file}: no such JTA annotation file")
        try:
            rows = np.asarray(json.loads(self.annotation_file.read_text()), dtype=np.float64)
        except ValueError as exc:
            raise UserError(f"{self.annotation_file}: not a JTA joint array: {exc}") from exc
        if rows.ndim != 2 or rows.shape[1] != len(JTA_COLUMNS):
            raise UserError(
                f"{self.annotation_file}: expected rows of {len(JTA_COLUMNS)} values "
                f"({', '.join(JTA_COLUMNS)}), got shape {rows.shape}"
            )
        self.rows = rows
        self.frames = np.unique(rows[:, 0]).astype(np.int64)

    def __len__(self) -> int:
        return len(self.frames)

    def __getitem__(self, index: int) -> Sample:
        frame = int(self.frames[index])
        rows = self.rows[self.rows[:, 0] == frame]
        image = _read_image(self.frames_dir / f"{frame}.jpg")
        _, boxes, visible = jta_boxes(rows, self.pad)
        h, w = image.shape[:2]
        in_view = (boxes[:, 2] > 0) & (boxes[:, 0] < w) & (boxes[:, 3] > 0) & (boxes[:, 1] < h)
        few = visible * JTA_JOINTS < self.min_visible_joints
        return Sample(
            image=image,
            boxes=boxes,
            instance_labels=None,
            amodal_masks=None,
            visible_fraction=visible,
            ignore=few | ~in_view,
            source=f"{self.annotation_file.name}:{frame}",
        )
