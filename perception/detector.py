"""Object detectors: boxes + instance masks per image, behind one interface.

The sensor network and the onboard grasp perception consume :class:`Detection` lists only, so a
learned model (the paper: YOLOv8 instance segmentation on the edge sensors, MM-Grounding-DINO +
NanoSAM on the robot) plugs in as another :class:`Detector`. In simulation
:class:`SegmentationDetector` reads the renderer's instance segmentation.
"""

from __future__ import annotations

import abc
from dataclasses import dataclass

import numpy as np

from anticipate.robot.interface import RGBDFrame

__all__ = ["Detection", "Detector", "SegmentationDetector"]


@dataclass
class Detection:
    """One detected object instance in an image.

    Attributes:
        box: ``(u_min, v_min, u_max, v_max)`` pixel bounding box (inclusive).
        mask: ``(H, W)`` boolean instance mask.
        cls: Class name (``table``, ``chair``, ``person``, ``robot``...).
        score: Detector confidence 0..1.
        object_hint: An object id the source knows (the simulator's); never required downstream.
    """

    box: tuple[int, int, int, int]
    mask: np.ndarray
    cls: str
    score: float
    object_hint: str | None = None

    @property
    def area(self) -> int:
        """Pixels in the mask."""
        return int(np.count_nonzero(self.mask))

    def touches_border(self, margin: int = 1) -> bool:
        """Whether the mask reaches within ``margin`` pixels of the image border."""
        h, w = self.mask.shape
        u0, v0, u1, v1 = self.box
        return u0 < margin or v0 < margin or u1 >= w - margin or v1 >= h - margin


class Detector(abc.ABC):
    """Turns an RGB-D frame into instance detections."""

    @abc.abstractmethod
    def detect(self, frame: RGBDFrame) -> list[Detection]:
        """Detections in ``frame`` (an empty list when nothing is found; never raises on a frame
        without content)."""


class SegmentationDetector(Detector):
    """The simulated detector: one detection per instance id of ``frame.segmentation``.

    Args:
        classes: Keep only these classes (None: all).
        min_area: Instances with fewer pixels are dropped (the detector would miss them).
    """

    def __init__(self, classes: tuple[str, ...] | None = ("table", "chair"), min_area: int = 30) -> None:
        self.classes = None if classes is None else tuple(classes)
        self.min_area = int(min_area)

    def detect(self, frame: RGBDFrame) -> list[Detection]:
        """One detection per labelled instance of ``frame.segmentation`` (of the kept classes, large
        enough), in the order of the instance ids."""
        seg = frame.segmentation
        if seg is None or not frame.instance_labels:
            return []
        seg = np.asarray(seg)
        if seg.ndim != 2 or seg.size == 0:
            return []
        out: list[Detection] = []
        present = np.unique(seg)
        for inst in present:
            label = frame.instance_labels.get(int(inst))
            if label is None:
                continue
            cls, object_id = label
            if self.classes is not None and cls not in self.classes:
                continue
            mask = seg == inst
            n = int(np.count_nonzero(mask))
            if n < self.min_area:
                continue
            rows = np.flatnonzero(mask.any(axis=1))
            cols = np.flatnonzero(mask.any(axis=0))
            box = (int(cols[0]), int(rows[0]), int(cols[-1]), int(rows[-1]))
            out.append(Detection(box=box, mask=mask, cls=cls, score=1.0, object_hint=object_id))
        return out
