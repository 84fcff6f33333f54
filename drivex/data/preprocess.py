"""Frame and fixation pre-processing (SPEC §2).

A frame of any size is resized keeping its aspect ratio and centred with zero padding in the model's
input (DRIVE: 480x640, so a 792x330 DADA frame becomes 640x266 with 107 rows of padding above and
below). :class:`Letterbox` holds that geometry once and maps images and points both ways; the
agent's fixation action (two numbers in [-1, 1], y up) lives in the *unpadded* part of the input.
"""

from __future__ import annotations

from dataclasses import dataclass

import cv2
import numpy as np

#: DRIVE's image statistics (RGB, images scaled to [0, 1]).
DRIVE_MEAN = (0.218, 0.220, 0.209)
DRIVE_STD = (0.277, 0.280, 0.277)


#: How far a video's aspect ratio may differ from the training footage's (relatively) before
#: :func:`crop_to_aspect` crops it.
ASPECT_TOLERANCE = 0.02


def mirror_point(point_xy: tuple[float, float] | None, width: int) -> tuple[float, float] | None:
    """A point in a ``width``-pixel-wide frame -> the same point in the frame flipped left-right (None stays
    None): ``x -> width - x``, as :meth:`drivex.data.clip.Clip.mirror` moves fixations."""
    if point_xy is None:
        return None
    return float(np.clip(width - point_xy[0], 0, width - 1)), float(point_xy[1])


def mirror_box(box: tuple[float, float, float, float] | None, width: int) -> tuple[float, float, float, float] | None:
    """An (x0, y0, x1, y1) box -> the same box in the frame flipped left-right (None stays None)."""
    if box is None:
        return None
    return float(width - box[2]), float(box[1]), float(width - box[0]), float(box[3])


@dataclass(frozen=True)
class FrameCrop:
    """A centred window of a ``(src_h, src_w)`` frame: rows ``y0:y0 + h``, columns ``x0:x0 + w``."""

    y0: int
    x0: int
    h: int
    w: int

    def as_dict(self) -> dict[str, int]:
        """``{"x", "y", "width", "height"}`` of the window in the whole frame's pixels, as the CLI's JSON says it."""
        return {"x": self.x0, "y": self.y0, "width": self.w, "height": self.h}

    def apply(self, image: np.ndarray) -> np.ndarray:
        """(src_h, src_w[, C]) -> (h, w[, C]), contiguous."""
        return np.ascontiguousarray(image[self.y0:self.y0 + self.h, self.x0:self.x0 + self.w])

    def to_crop(self, point_xy: tuple[float, float] | None) -> tuple[float, float] | None:
        """A point in the whole frame's pixels -> the crop's (None stays None), clipped to the crop."""
        if point_xy is None:
            return None
        return (float(np.clip(point_xy[0] - self.x0, 0, self.w - 1)),
                float(np.clip(point_xy[1] - self.y0, 0, self.h - 1)))

    def box_to_crop(self, box: tuple[float, float, float, float] | None) -> tuple[float, float, float, float] | None:
        """An (x0, y0, x1, y1) box in the whole frame's pixels -> the crop's, clipped to it."""
        if box is None:
            return None
        (ax, ay), (bx, by) = self.to_crop(box[:2]), self.to_crop(box[2:])
        return ax, ay, bx, by


def crop_to_aspect(src_h: int, src_w: int, aspect_hw: tuple[int, int]) -> FrameCrop | None:
    """The centred crop that gives a ``(src_h, src_w)`` frame the aspect ratio of ``aspect_hw`` (e.g. the
    training footage's (330, 792)): rows cut above and below a frame that is relatively taller (a 16:9
    dashcam against DADA's 2.4:1), columns left and right of one that is wider. None when the two aspects
    already agree within :data:`ASPECT_TOLERANCE`."""
    target = aspect_hw[1] / aspect_hw[0]
    if abs(src_w / src_h - target) <= ASPECT_TOLERANCE * target:
        return None
    if src_w / src_h < target:  # taller: keep the full width
        h = max(1, min(src_h, round(src_w / target)))
        return FrameCrop((src_h - h) // 2, 0, h, src_w)
    w = max(1, min(src_w, round(src_h * target)))
    return FrameCrop(0, (src_w - w) // 2, src_h, w)


@dataclass(frozen=True)
class Letterbox:
    """Aspect-preserving resize of a ``(src_h, src_w)`` image into an ``(in_h, in_w)`` input.

    The image fills the input's width when it is relatively wider (rows padded above and below),
    else its height (columns padded left and right). Sizes follow DRIVE's integer arithmetic. With
    ``crop`` only that window of the source frame is fitted (:func:`crop_to_aspect`: footage of another
    aspect than the training footage's); points still come and go in the whole frame's pixels.
    """

    src_h: int
    src_w: int
    in_h: int
    in_w: int
    crop: FrameCrop | None = None

    def __post_init__(self) -> None:
        if min(self.src_h, self.src_w, self.in_h, self.in_w) <= 0:
            raise ValueError(f"sizes must be positive: source {self.src_h}x{self.src_w}, "
                             f"input {self.in_h}x{self.in_w}")

    @property
    def view_wh(self) -> tuple[int, int]:
        """(W, H) of the part of the source frame that is fitted: the crop, or the whole frame."""
        return (self.crop.w, self.crop.h) if self.crop is not None else (self.src_w, self.src_h)

    @property
    def _origin(self) -> tuple[int, int]:
        return (self.crop.x0, self.crop.y0) if self.crop is not None else (0, 0)

    @property
    def fills_width(self) -> bool:
        """True when padding goes above and below (the usual dashcam case)."""
        w, h = self.view_wh
        return w * self.in_h >= h * self.in_w

    @property
    def new_h(self) -> int:
        """Rows of image inside the input."""
        w, h = self.view_wh
        return h * self.in_w // w if self.fills_width else self.in_h

    @property
    def new_w(self) -> int:
        """Columns of image inside the input."""
        w, h = self.view_wh
        return self.in_w if self.fills_width else w * self.in_h // h

    @property
    def offset_y(self) -> int:
        return (self.in_h - self.new_h) // 2

    @property
    def offset_x(self) -> int:
        return (self.in_w - self.new_w) // 2

    @property
    def scale_x(self) -> float:
        return self.new_w / self.view_wh[0]

    @property
    def scale_y(self) -> float:
        return self.new_h / self.view_wh[1]

    # -- images ----------------------------------------------------------------------------------
    def pad_image(self, image: np.ndarray) -> np.ndarray:
        """(src_h, src_w, C) or (src_h, src_w) -> same dtype at (in_h, in_w[, C]), bilinear, zero-padded."""
        if image.shape[:2] != (self.src_h, self.src_w):
            raise ValueError(f"image is {image.shape[1]}x{image.shape[0]}, letterbox expects "
                             f"{self.src_w}x{self.src_h}")
        if self.crop is not None:
            image = self.crop.apply(image)
        resized = cv2.resize(image, (self.new_w, self.new_h), interpolation=cv2.INTER_LINEAR)
        out = np.zeros((self.in_h, self.in_w) + image.shape[2:], dtype=image.dtype)
        out[self.offset_y:self.offset_y + self.new_h, self.offset_x:self.offset_x + self.new_w] = resized
        return out

    def image_region(self, map_hw: tuple[int, int]) -> tuple[int, int, int, int]:
        """(y0, y1, x0, x1) of the unpadded image inside a map of ``map_hw`` that covers the whole input
        (e.g. a 1/8-resolution saliency map), so maps can be cropped to the video's own frame."""
        sy, sx = map_hw[0] / self.in_h, map_hw[1] / self.in_w
        y0, x0 = int(round(self.offset_y * sy)), int(round(self.offset_x * sx))
        y1, x1 = int(round((self.offset_y + self.new_h) * sy)), int(round((self.offset_x + self.new_w) * sx))
        return y0, max(y1, y0 + 1), x0, max(x1, x0 + 1)

    # -- points ----------------------------------------------------------------------------------
    def to_input(self, points_xy: np.ndarray) -> np.ndarray:
        """Source pixels (..., 2) -> input pixels, rounded to int and clipped; (0, 0) stays (0, 0)."""
        p = np.asarray(points_xy, dtype=np.float64)
        ox, oy = self._origin
        x = np.clip(np.rint((p[..., 0] - ox) * self.scale_x + self.offset_x), 0, self.in_w - 1)
        y = np.clip(np.rint((p[..., 1] - oy) * self.scale_y + self.offset_y), 0, self.in_h - 1)
        out = np.stack([x, y], axis=-1)
        out[~has_fixation(p)] = 0
        return out

    def to_source(self, points_xy: np.ndarray) -> np.ndarray:
        """Input pixels (..., 2) -> source-video pixels (float), clipped to the part of the frame fitted."""
        p = np.asarray(points_xy, dtype=np.float64)
        (ox, oy), (w, h) = self._origin, self.view_wh
        x = ox + np.clip((p[..., 0] - self.offset_x) / self.scale_x, 0, w - 1)
        y = oy + np.clip((p[..., 1] - self.offset_y) / self.scale_y, 0, h - 1)
        return np.stack([x, y], axis=-1)

    def view_box(self, box):
        """An (x0, y0, x1, y1) box (or None) in the whole frame's pixels -> in those of :attr:`view_wh`."""
        return box if self.crop is None or box is None else self.crop.box_to_crop(tuple(box))

    def action_to_point(self, scales: np.ndarray) -> np.ndarray:
        """Fixation action (..., 2) in [-1, 1]^2 (x right, y up) -> input pixels (float).

        SPEC §2: ``x = clip(new_w/2 (1 + sx), max new_w - 1) + off_x`` and
        ``y = clip(new_h/2 (1 - sy), max new_h - 1) + off_y``.
        """
        s = np.asarray(scales, dtype=np.float64)
        x = np.clip(self.new_w / 2 * (1 + s[..., 0]), 0, self.new_w - 1) + self.offset_x
        y = np.clip(self.new_h / 2 * (1 - s[..., 1]), 0, self.new_h - 1) + self.offset_y
        return np.stack([x, y], axis=-1)

    def point_to_action(self, points_xy: np.ndarray) -> np.ndarray:
        """Inverse of :meth:`action_to_point` (input pixels -> action in [-1, 1]^2)."""
        p = np.asarray(points_xy, dtype=np.float64)
        sx = (p[..., 0] - self.offset_x) / (self.new_w / 2) - 1
        sy = 1 - (p[..., 1] - self.offset_y) / (self.new_h / 2)
        return np.clip(np.stack([sx, sy], axis=-1), -1.0, 1.0)


def has_fixation(points_xy: np.ndarray) -> np.ndarray:
    """(..., 2) -> (...) bool: a fixation exists where x > 0 and y > 0 ((0, 0) means none)."""
    p = np.asarray(points_xy)
    return (p[..., 0] > 0) & (p[..., 1] > 0)


def normalise(image_uint8: np.ndarray) -> np.ndarray:
    """(H, W, 3) uint8 RGB -> (3, H, W) float32 scaled to [0, 1] and standardised with DRIVE's statistics."""
    x = image_uint8.astype(np.float32) / 255.0
    x = (x - np.asarray(DRIVE_MEAN, np.float32)) / np.asarray(DRIVE_STD, np.float32)
    return np.ascontiguousarray(x.transpose(2, 0, 1))


def denormalise(chw: np.ndarray) -> np.ndarray:
    """Inverse of :func:`normalise`: (3, H, W) float -> (H, W, 3) uint8."""
    x = chw.transpose(1, 2, 0) * np.asarray(DRIVE_STD, np.float32) + np.asarray(DRIVE_MEAN, np.float32)
    return np.clip(np.rint(x * 255.0), 0, 255).astype(np.uint8)


def prepare_frame(frame_rgb: np.ndarray, letterbox: Letterbox) -> np.ndarray:
    """One video frame -> the model's (3, in_h, in_w) float32 input."""
    return normalise(letterbox.pad_image(frame_rgb))
