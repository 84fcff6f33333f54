"""Foveal vision F(I, p): sharp at the fixation p, increasingly blurred away from it (SPEC §3).

The frame is split into a Laplacian pyramid; each band is weighted by a Gaussian centred at the
fixation and the bands are summed back coarse to fine. This follows DRIVE's ``TorchFovea`` with
kornia's ``PyrDown``/``PyrUp`` (5x5 binomial blur with reflect border, bilinear resampling by 2),
batched: every sample has its own fixation.

``pyr_down`` and ``pyr_up`` below define the operators but are not run per frame. Both are linear
and separable, so along one axis each is a fixed banded matrix (reflect border, clamped bilinear
taps and the nearest fix-up of odd sizes included) that is built once by running them on an
identity. A pyramid step is then one matrix product per axis (:class:`AxisOperator`), which on CPU
costs a few times less than the blur and the resampling it replaces. Levels below the finest are
kept width-major, ``(w, B, C, h)``: in that layout both axes are plain 2-D products and no
transposing copy is ever made; the first product reads the frames and the last writes the output
as (B, C, H, W).

The pyramid depends on the frames only, so :meth:`Fovea.pyramid` can be computed once per frame
and :meth:`Fovea.recombine` called for each fixation; ``forward`` does both.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass
from typing import NamedTuple

import torch
import torch.nn.functional as F
from torch import nn

_DOWN_BLOCK = 16
"""Output rows per block of a down operator (a block reads 2 * 16 + 4 inputs); measured on CPU."""
_UP_BLOCK = 32
"""Output rows per block of an up operator (a block reads 32 / 2 + 3 inputs); measured on CPU."""


@dataclass(frozen=True)
class FoveaConfig:
    """How strongly and how widely the image is blurred around the fixation."""

    levels: int = 5
    """Number of Laplacian bands (DRIVE: 5)."""
    sigma: float | None = None
    """Gaussian weight sigma in input pixels; ``None`` means ``min(H, W) / 6`` (DRIVE: 80 at 480x640)."""
    factor: float = 2.0
    """The weight kernel is made this many times the image size so that any crop around an
    in-image fixation stays inside it (DRIVE: 2)."""


def binomial_blur(x: torch.Tensor) -> torch.Tensor:
    """Blur every channel of ``x`` (B, C, H, W) with kornia's pyramid kernel, reflect border.

    The kernel ``outer([1, 4, 6, 4, 1], [1, 4, 6, 4, 1]) / 256`` is separable; applying it as two
    1-D passes of shifted slices is several times faster on CPU than a 5x5 single-channel conv2d
    and equal to it up to float rounding. The taps are integers, so no kernel buffer is needed.
    """
    p = F.pad(x, (2, 2, 2, 2), mode="reflect")
    p = p[..., :-4] + p[..., 4:] + 4.0 * (p[..., 1:-3] + p[..., 3:-1]) + 6.0 * p[..., 2:-2]
    p = p[..., :-4, :] + p[..., 4:, :] + 4.0 * (p[..., 1:-3, :] + p[..., 3:-1, :]) + 6.0 * p[..., 2:-2, :]
    return p * (1.0 / 256.0)


def pyr_down(x: torch.Tensor) -> torch.Tensor:
    """Blur then halve (B, C, H, W) -> (B, C, H // 2, W // 2), bilinear as kornia's ``pyrdown``."""
    h, w = x.shape[-2:]
    return F.interpolate(binomial_blur(x), size=(h // 2, w // 2), mode="bilinear", align_corners=False)


def pyr_up(x: torch.Tensor) -> torch.Tensor:
    """Double then blur (B, C, H, W) -> (B, C, 2H, 2W), bilinear as kornia's ``pyrup``."""
    h, w = x.shape[-2:]
    return binomial_blur(F.interpolate(x, size=(2 * h, 2 * w), mode="bilinear", align_corners=False))


def _fit(x: torch.Tensor, size: tuple[int, int]) -> torch.Tensor:
    """Nearest-resize to ``size`` when odd sizes made a pyramid level one pixel off (as DRIVE does)."""
    return x if tuple(x.shape[-2:]) == tuple(size) else F.interpolate(x, size=size, mode="nearest")


def _axis_matrix(op: Callable[[torch.Tensor], torch.Tensor], n: int) -> torch.Tensor:
    """The (n_out, n) matrix of a separable image operator along one axis of length ``n``.

    ``op`` runs on ``n`` images whose column j is one and all else zero; as every step is separable
    and keeps constant columns constant, row 0 of output image j is column j of the matrix. The
    other axis is 4 long, enough for the reflect border; both axes of a square op share the matrix.
    It runs in float32, like the frames: bilinear taps at odd sizes (scale not exactly 2) are then
    rounded as resampling the frames would round them.
    """
    eye = torch.eye(n).view(n, 1, 1, n).expand(n, 1, 4, n).contiguous()
    return op(eye)[:, 0, 0, :].T.contiguous()


def down_matrix(n: int) -> torch.Tensor:
    """``pyr_down`` along an axis of length n: (n // 2, n)."""
    return _axis_matrix(pyr_down, n)


def up_matrix(n_coarse: int, n_fine: int) -> torch.Tensor:
    """``pyr_up`` from ``n_coarse`` then the nearest fix-up to ``n_fine``: (n_fine, n_coarse)."""
    return _axis_matrix(lambda x: _fit(pyr_up(x), (2 * x.shape[-2], n_fine)), n_coarse)


class AxisOperator:
    """A banded linear map ``y = M x`` along one axis, applied as matrix products over row blocks.

    Block k of ``block`` output rows reads only a window of ``width`` inputs starting at
    ``start + (k - 1) * step``. The first and the last block, where the borders bend the band, are
    products of their own; the blocks between are one batched product over overlapping windows, a
    strided view of the input, so nothing is copied. A map too small or too irregular for blocks
    (a bilinear step that is not exactly 2, at odd sizes) is one dense product. Products whose
    input needs gradients use the dense matrix, which autograd supports (``out=`` does not).
    """

    def __init__(self, matrix: torch.Tensor, block: int):
        self.n_out, self.n_in = matrix.shape
        self.dense = matrix
        self.block = block
        self.blocks = -(-self.n_out // block)
        self.banded = self._find_band(matrix)

    def _find_band(self, matrix: torch.Tensor) -> bool:
        k_all, b = self.blocks, self.block
        if k_all < 4:
            return False
        cols = torch.arange(self.n_in)
        nonzero = matrix != 0
        lo = [int(cols[nonzero[k * b:(k + 1) * b].any(0)].min()) for k in range(k_all)]
        hi = [int(cols[nonzero[k * b:(k + 1) * b].any(0)].max()) + 1 for k in range(k_all)]
        step = (lo[k_all - 2] - lo[1]) // (k_all - 3)
        starts = [lo[1] + step * (k - 1) for k in range(1, k_all - 1)]
        width = max(h - s for s, h in zip(starts, hi[1:-1], strict=True))
        if step <= 0 or any(s > low for s, low in zip(starts, lo[1:-1], strict=True)) or starts[-1] + width > self.n_in:
            return False
        self.step, self.start, self.width = step, starts[0], width
        self.first_end, self.last_start = hi[0], lo[-1]
        self.first = matrix[:b, :hi[0]].contiguous()
        self.middle = torch.stack([matrix[k * b:(k + 1) * b, s:s + width] for k, s in enumerate(starts, start=1)])
        self.last = matrix[b * (k_all - 1):, lo[-1]:].contiguous()
        return True

    def to(self, device: torch.device, dtype: torch.dtype) -> AxisOperator:
        """A copy with its matrices on ``device`` in ``dtype``."""
        new = object.__new__(AxisOperator)
        new.__dict__.update({k: v.to(device, dtype) if isinstance(v, torch.Tensor) else v
                             for k, v in self.__dict__.items()})
        return new

    def rows(self, x: torch.Tensor) -> torch.Tensor:
        """``M @ x``: (n_in, R) -> (n_out, R). ``x`` may be any strided view with a unit stride."""
        if not self.banded or (x.requires_grad and torch.is_grad_enabled()):
            return self.dense @ x
        b, k_mid, r = self.block, self.blocks - 2, x.shape[1]
        s0, s1 = x.stride()
        windows = x.as_strided((k_mid, self.width, r), (self.step * s0, s0, s1),
                               x.storage_offset() + self.start * s0)
        out = x.new_empty(self.n_out, r)
        torch.mm(self.first, x[:self.first_end], out=out[:b])
        torch.bmm(self.middle, windows, out=out[b:b * (k_mid + 1)].view(k_mid, b, r))
        torch.mm(self.last, x[self.last_start:], out=out[b * (k_mid + 1):])
        return out

    def cols(self, x: torch.Tensor) -> torch.Tensor:
        """``x @ M.T``: (R, n_in) -> (R, n_out). ``x`` may be any strided view with a unit stride."""
        if not self.banded or (x.requires_grad and torch.is_grad_enabled()):
            return x @ self.dense.T
        b, k_mid, r = self.block, self.blocks - 2, x.shape[0]
        s0, s1 = x.stride()
        windows = x.as_strided((k_mid, r, self.width), (self.step * s1, s0, s1),
                               x.storage_offset() + self.start * s1)
        out = x.new_empty(r, self.n_out)
        torch.mm(x[:, :self.first_end], self.first.T, out=out[:, :b])
        torch.bmm(windows, self.middle.transpose(1, 2),
                  out=out[:, b:b * (k_mid + 1)].view(r, k_mid, b).transpose(0, 1))
        torch.mm(x[:, self.last_start:], self.last.T, out=out[:, b * (k_mid + 1):])
        return out


def _subtract_into(a: torch.Tensor, b: torch.Tensor) -> torch.Tensor:
    """``a - b``, written over ``b`` (a fresh product) unless autograd needs both: at full size a new
    tensor means thousands of page faults, which cost about as much as the subtraction."""
    if torch.is_grad_enabled() and (a.requires_grad or b.requires_grad):
        return a - b
    return torch.sub(a, b, out=b)


class _LevelOperators(NamedTuple):
    """The four axis operators of one pyramid level: down to the next level, up from it."""

    down_h: AxisOperator
    down_w: AxisOperator
    up_h: AxisOperator
    up_w: AxisOperator


class FoveaPyramid(NamedTuple):
    """A batch's Laplacian pyramid, as :meth:`Fovea.pyramid` returns it and :meth:`Fovea.recombine` takes it.

    Level 0 is (B, C, H, W); level l >= 1 is stored width-major, (w_l, B, C, h_l).
    """

    bands: tuple[torch.Tensor, ...]
    """``bands[l]`` = the image at level l minus the up-projection of level l + 1."""
    residual: torch.Tensor
    """Up-projection of the coarsest blur at level L-1's size: ``bands[L-1] + residual`` is that level's image."""


class _CropTables(NamedTuple):
    """What cropping every level's weight around B fixations at once needs; levels are laid end to end.

    A weight is rank one (a separable Gaussian through separable operators), so it is stored as
    the column through its peak (i, j) and the row through it over the peak value:
    ``weight = outer(weight[:, j], weight[i, :] / weight[i, j])`` to float rounding (2e-7).
    """

    centre: torch.Tensor
    """(L, 1, 2) kernel centre (x, y) of each level."""
    last_start: torch.Tensor
    """(L, 1, 2) int64, the largest crop start (x, y) that keeps the crop in the kernel."""
    scale: torch.Tensor
    """(L, 1, 1) 2 ** level: fixations in input pixels to level pixels."""
    limit: torch.Tensor
    """(2,) the largest in-image fixation (x, y)."""
    columns: torch.Tensor
    """Every level's weight column through the peak."""
    rows: torch.Tensor
    """Every level's weight row through the peak, over the peak value."""
    row_level: torch.Tensor
    """(sum h_l,) for each row of each level's crop: its level..."""
    row_offset: torch.Tensor
    """...and its index in ``columns`` when the crop starts at 0."""
    col_level: torch.Tensor
    """(sum w_l,) the same for the crops' columns, into ``rows``."""
    col_offset: torch.Tensor

    @staticmethod
    def build(weights: list[torch.Tensor], level_shapes: list[tuple[int, int]]) -> _CropTables:
        """Tables for ``weights`` (finest first) cropped to ``level_shapes`` (then the image's (H, W) first)."""
        height, width = level_shapes[0]
        columns, rows, row_level, row_offset, col_level, col_offset = [], [], [], [], [], []
        for level, (weight, (h, w)) in enumerate(zip(weights, level_shapes, strict=False)):
            i, j = divmod(int(weight.argmax()), weight.shape[1])
            row_level.append(torch.full((h,), level))
            row_offset.append(sum(len(c) for c in columns) + torch.arange(h))
            col_level.append(torch.full((w,), level))
            col_offset.append(sum(len(r) for r in rows) + torch.arange(w))
            columns.append(weight[:, j])
            rows.append(weight[i, :] / weight[i, j])
        kernels = [tuple(weight.shape) for weight in weights]
        return _CropTables(
            centre=torch.tensor([[[kw / 2.0, kh / 2.0]] for kh, kw in kernels]),
            last_start=torch.tensor([[[kw - w, kh - h]] for (kh, kw), (h, w) in zip(kernels, level_shapes,
                                                                                     strict=False)]),
            scale=torch.tensor([2.0**level for level in range(len(weights))]).view(-1, 1, 1),
            limit=torch.tensor([width - 1.0, height - 1.0]),
            columns=torch.cat(columns), rows=torch.cat(rows), row_level=torch.cat(row_level),
            row_offset=torch.cat(row_offset), col_level=torch.cat(col_level), col_offset=torch.cat(col_offset))


def gaussian_weight(height: int, width: int, sigma: float) -> torch.Tensor:
    """Gaussian of peak 1 centred at (round(width/2), round(height/2)), shape (height-1, width-1).

    The grid is one short of ``height`` x ``width`` on each side, as in DRIVE's ``createFilter``
    (``arange(-c, n - c - 1)``); keeping that keeps the crops aligned pixel for pixel with DRIVE.
    """
    xc, yc = int(round(width * 0.5)), int(round(height * 0.5))
    xs = torch.arange(-xc, width - xc - 1, dtype=torch.float32)
    ys = torch.arange(-yc, height - yc - 1, dtype=torch.float32)
    d2 = ys[:, None] ** 2 + xs[None, :] ** 2
    g = torch.exp(-d2 / (2.0 * sigma * sigma))
    return g / g.max()


class Fovea(nn.Module):
    """Foveate frames at per-sample fixations: ``forward(images (B, C, H, W), fixation_xy (B, 2))``.

    Fixations are ``(x, y)`` in input pixels. Points outside the image are clamped to its border
    (DRIVE would index outside its kernel there).
    """

    def __init__(self, image_shape: tuple[int, int], config: FoveaConfig | None = None):
        super().__init__()
        self.config = config or FoveaConfig()
        self.image_shape = (int(image_shape[0]), int(image_shape[1]))
        h, w = self.image_shape
        levels = self.config.levels
        if min(h, w) >> levels == 0:
            raise ValueError(f"image {h}x{w} is too small for a {levels}-level pyramid")
        sigma = self.config.sigma if self.config.sigma is not None else min(h, w) / 6.0
        self.sigma = float(sigma)
        weight = gaussian_weight(int(math.floor(self.config.factor * h)),
                                 int(math.floor(self.config.factor * w)), self.sigma)[None, None]
        # Derived from the config, so kept out of state_dict (persistent=False) but moved by .to().
        for level in range(levels):
            self.register_buffer(f"weight_{level}", weight[0, 0].clone(), persistent=False)
            weight = pyr_down(weight)
        self.level_shapes = [(h >> level, w >> level) for level in range(levels + 1)]
        """(h, w) of each level, finest first, then of the last blur."""
        self._crop_tables = _CropTables.build(self.weights(), self.level_shapes)
        # The operators follow the input's device and dtype (_operators), not .to(): kept off the buffers.
        self._cpu_operators = [
            _LevelOperators(AxisOperator(down_matrix(hl), _DOWN_BLOCK), AxisOperator(down_matrix(wl), _DOWN_BLOCK),
                            AxisOperator(up_matrix(hn, hl), _UP_BLOCK), AxisOperator(up_matrix(wn, wl), _UP_BLOCK))
            for (hl, wl), (hn, wn) in zip(self.level_shapes[:-1], self.level_shapes[1:], strict=True)]
        # Both follow the input's device (and dtype), converted on first use.
        self._operator_cache: dict[tuple[torch.device, torch.dtype], list[_LevelOperators]] = {}
        self._crop_cache: dict[torch.device, _CropTables] = {}

    def weights(self) -> list[torch.Tensor]:
        """The Gaussian weight at each pyramid level, finest first: ``[(Hk_0, Wk_0), ...]``."""
        return [getattr(self, f"weight_{level}") for level in range(self.config.levels)]

    def _operators(self, device: torch.device, dtype: torch.dtype) -> list[_LevelOperators]:
        key = (device, dtype)
        if key not in self._operator_cache:
            self._operator_cache[key] = [_LevelOperators(*(op.to(device, dtype) for op in level))
                                         for level in self._cpu_operators]
        return self._operator_cache[key]

    def pyramid(self, images: torch.Tensor) -> FoveaPyramid:
        """The Laplacian pyramid of ``images`` (B, C, H, W); it does not depend on the fixation."""
        assert images.dim() == 4 and tuple(images.shape[-2:]) == self.image_shape, (
            f"expected (B, C, {self.image_shape[0]}, {self.image_shape[1]}), got {tuple(images.shape)}")
        b, c = images.shape[:2]
        n = b * c
        last = self.config.levels - 1
        # Level l as a (w_l, n * h_l) matrix; at l = 0 that is a transposed view of the frames.
        current = images.reshape(n * self.image_shape[0], self.image_shape[1]).T
        bands = []
        for level, op in enumerate(self._operators(images.device, images.dtype)):
            (h, w), (h_next, w_next) = self.level_shapes[level], self.level_shapes[level + 1]
            down = op.down_h.cols(op.down_w.rows(current).view(w_next * n, h))  # (w_next * n, h_next)
            up_h = op.up_h.cols(down).view(w_next, n * h)
            if level == 0:
                image, up = images, op.up_w.cols(up_h.T).view(b, c, h, w)
            else:
                image, up = current.view(w, b, c, h), op.up_w.rows(up_h).view(w, b, c, h)
            # The last up-projection is also the residual, so it is kept.
            bands.append(image - up if level == last else _subtract_into(image, up))
            current = down.view(w_next, n * h_next)
        return FoveaPyramid(tuple(bands), up)

    def recombine(self, pyramid: FoveaPyramid, fixation_xy: torch.Tensor) -> torch.Tensor:
        """Weight each band of ``pyramid`` around ``fixation_xy`` (B, 2) and sum coarse to fine -> (B, C, H, W).

        ``fovea_l = up(fovea_{l+1}) + band_l * weight_l``, from ``fovea_{L-1} = residual + band_{L-1} * weight_{L-1}``.
        """
        b, c = pyramid.bands[0].shape[:2]
        assert fixation_xy.shape == (b, 2), f"fixation_xy {tuple(fixation_xy.shape)}"
        device = pyramid.residual.device
        ops = self._operators(device, pyramid.residual.dtype)
        crops = self._crop_weights(fixation_xy.to(device, torch.float32))
        last = self.config.levels - 1
        for level in range(last, -1, -1):
            h, w = self.level_shapes[level]
            rows, cols = crops[level]
            if level == 0:
                weight = (rows[:, :, None] * cols[:, None, :]).unsqueeze(1)  # (B, 1, h, w)
            else:
                weight = (cols.T[:, :, None] * rows[None, :, :]).unsqueeze(2)  # (w, B, 1, h)
            if level == last:
                fovea = torch.addcmul(pyramid.residual, pyramid.bands[level], weight)
                continue
            h_next, w_next = self.level_shapes[level + 1]
            up_h = ops[level].up_h.cols(fovea.reshape(w_next * b * c, h_next)).view(w_next, b * c * h)
            if level == 0:
                fovea = ops[0].up_w.cols(up_h.T).view(b, c, h, w)
            else:
                fovea = ops[level].up_w.rows(up_h).view(w, b, c, h)
            fovea.addcmul_(pyramid.bands[level], weight)
        return fovea

    def forward(self, images: torch.Tensor, fixation_xy: torch.Tensor) -> torch.Tensor:
        """Foveated ``images`` (B, C, H, W) at ``fixation_xy`` (B, 2) -> (B, C, H, W)."""
        assert fixation_xy.shape == (images.shape[0], 2), f"fixation_xy {tuple(fixation_xy.shape)}"
        return self.recombine(self.pyramid(images), fixation_xy)

    def laplacian_pyramid(self, images: torch.Tensor) -> tuple[list[torch.Tensor], torch.Tensor]:
        """Bands ``[(B, C, H, W), (B, C, H/2, W/2), ...]`` and the coarsest low-pass residual.

        The residual is the up-projected blur of the last level, (B, C, H/2^(L-1), W/2^(L-1)),
        so that ``band[L-1] + residual`` is exactly that level's image (DRIVE's convention).
        This is :meth:`pyramid` with every level turned back to (B, C, h, w), for inspection.
        """
        pyramid = self.pyramid(images)
        bands = [band if level == 0 else band.permute(1, 2, 3, 0) for level, band in enumerate(pyramid.bands)]
        residual = pyramid.residual if self.config.levels == 1 else pyramid.residual.permute(1, 2, 3, 0)
        return bands, residual

    def _crop_weights(self, fixation_xy: torch.Tensor) -> list[tuple[torch.Tensor, torch.Tensor]]:
        """Each level's weight cropped around each fixation, as rank-one factors: ``[(rows (B, h), cols (B, w))]``.

        Two 1-D crops stand for the 2-D one (see :class:`_CropTables`); all levels are gathered at once.
        """
        device = fixation_xy.device
        if device not in self._crop_cache:
            self._crop_cache[device] = _CropTables(*(t.to(device) for t in self._crop_tables))
        t = self._crop_cache[device]
        fix = fixation_xy.clamp(min=torch.zeros_like(t.limit), max=t.limit)
        # DRIVE: the crop's top-left is (kernel size / 2 - fixation), truncated toward zero.
        starts = (t.centre - fix / t.scale).to(torch.int64).clamp_(min=0).minimum(t.last_start)  # (L, B, (x, y))
        rows = t.columns[starts[t.row_level, :, 1].T + t.row_offset]  # (B, sum h_l)
        cols = t.rows[starts[t.col_level, :, 0].T + t.col_offset]  # (B, sum w_l)
        heights, widths = zip(*self.level_shapes[:-1], strict=True)
        return list(zip(rows.split(heights, dim=1), cols.split(widths, dim=1), strict=True))
