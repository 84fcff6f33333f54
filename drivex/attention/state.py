"""The agent's observation vector (SPEC §3), DRIVE's and drivex's.

``state: drive`` is DRIVE's exactly: ``s = cat(L2norm(GMP(S * V)), L2norm(GAP(S * V)))``. The saliency
map gates the features, then each channel is summarised by its spatial maximum and mean; each half is
L2-normalised on its own so the peak and the average count equally. Pooling over space throws away
*where* things are and *how they move*, which is what anticipation and looking at the hazard need.

``state: drivex`` keeps DRIVE's vector and adds named parts (each can be dropped for an ablation by
naming the parts: ``pooled+where+gaze``):

- ``pooled``  (2C) DRIVE's state.
- ``where``   (16) where the fused saliency mass is: its soft-argmax (x, y) and spread, and its share on
  a coarse 3x4 grid (times 12, so a uniform map gives ones).
- ``motion``  (31) how things move and loom, from optical flow between the previous and this step: the
  flow's divergence (expansion rate) and speed on the 3x4 grid, the saliency-weighted divergence, flow
  and speed, and where the salient expansion is (its soft-argmax and log mass).
- ``gaze``    (4) the fixation the top-down pass used (x, y in [-1, 1]), whether there was one, and the
  previous accident score (the fusion weight's source).

Five more parts are not in ``drivex`` (runs made with it keep their state size); add them by name, e.g.
``drivex+glance``, ``drivex+course``, ``drivex+change`` or ``drivex+hazard``:

- ``glance``  (6) motion *where the agent looks*: the mean divergence in a small and a large window round
  the fixation (the centre before the first one), the small window's divergence and flow (x, y) less the
  whole frame's (what moves unlike the scene), and how salient the window is against the whole map.
  Whether the looked-at thing looms, and how it moves, is what tells a crash from a near miss late in a
  clip; pooled over the frame it is lost in the scene's own expansion.
- ``course``  (17) looming *on a collision course*. Seen from a moving camera, everything ahead expands,
  scenery included; what is on a collision course expands at a constant bearing, while scenery also slides
  outward, away from the focus of expansion, the further out the faster. Over a window of the map
  (:data:`COURSE_WINDOW` wide) the mean flow is how fast the window's content slides and the mean divergence
  how fast it expands; their ratio, ``miss = |mean flow| / (mean divergence / 2)``, is the content's distance
  from where it is heading in widths (about its distance from the focus of expansion for scenery, near 0 for
  what is coming straight at the camera). The course map is the expansion gated by
  ``exp(-(miss / COURSE_MISS)^2)``; the part is its 3x4 grid means, its log mass, its peak, where its mass is
  (soft-argmax) and how much of it is salient.
- ``change``  (47) what changed since the clip began: this step's ``where`` and ``motion`` less their mean
  over the clip's earlier steps (zeros at the first step). It takes out what a clip looks like
  throughout (a camera's mount, a road's own flow pattern, trees rushing past on one side) and leaves
  what is new, as a running mean carried from step to step (:attr:`StateInputs.history`, kept by
  whoever steps the clip: the environment, ``drivex explain``, the app's what-if).
- ``past``    (141) how the scene moved over the last half second: this step's ``where`` and ``motion`` less
  each of the previous :data:`PAST_LAGS` steps' (zeros for a step the clip has not had yet), carried like
  ``change``'s mean. DRIVE's policy sees one step; whether the looming grows or levels off (a crash against
  a near miss) is a change over steps, which a read-out of the state with its previous three steps finds
  (the perception ceiling in docs/experiments.md) and a one-step MLP can only learn from ``change``'s clip-long mean.
- ``hazard``  (8) where the image hazard detector (:mod:`drivex.attention.hazard`) is surest there is a hazard,
  and how it moves there: its map's peak (x, y) and ``glance``'s six numbers in windows round that peak
  instead of the fixation (:attr:`StateInputs.hazard`, the detector's probabilities on G's grid). G marks
  where drivers look, which before a hazard's onset is no more the hazard than any other road user; the
  detector is trained on the hazard's boxes. Read out beside the ``drivex`` state, the glance at its peak
  is what raised strict recall on four fresh seeds (the perception-ceiling section of docs/experiments.md).

Positions are in [-1, 1] over the whole model input (x right, y down).
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

import torch
import torch.nn.functional as F

from drivex.attention.motion import divergence

GRID = (3, 4)
_CELLS = GRID[0] * GRID[1]
#: What ``state: drivex`` is made of.
DRIVEX_PARTS = ("pooled", "where", "motion", "gaze")
#: Every part, in the order they are concatenated.
ALL_PARTS = (*DRIVEX_PARTS, "glance", "course", "change", "past", "hazard")
#: The parts ``change`` centres on the clip's running mean and ``past`` compares with the previous steps.
CHANGE_OF = ("where", "motion")
#: How many previous steps ``past`` compares this step with (at 6 steps/s, the last half second).
PAST_LAGS = 3
#: Half-sizes of ``glance``'s windows as shares of the map width (2 and 4 cells of the lite model's 40).
GLANCE_RADII = (0.05, 0.1)
#: Width of ``course``'s windows as a share of the map width (5 cells of the lite model's 40).
COURSE_WINDOW = 0.125
#: ``course``'s miss-distance scale in widths: content heading further than this from the camera is gated out.
COURSE_MISS = 0.1
# Flow is in widths per step (a few hundredths for traffic); scaled so typical values are about 1.
_FLOW_SCALE = 10.0


def attention_state(saliency: torch.Tensor, volume: torch.Tensor) -> torch.Tensor:
    """``saliency`` (B, 1, H, W) normalised map, ``volume`` (B, C, H, W) -> DRIVE's state (B, 2C)."""
    assert saliency.dim() == 4 and saliency.shape[1] == 1, f"saliency {tuple(saliency.shape)}"
    assert volume.shape[0] == saliency.shape[0] and volume.shape[2:] == saliency.shape[2:], (
        f"volume {tuple(volume.shape)} does not match saliency {tuple(saliency.shape)}")
    gated = saliency * volume
    peak = F.normalize(gated.amax(dim=(2, 3)), p=2, dim=1)
    mean = F.normalize(gated.mean(dim=(2, 3)), p=2, dim=1)
    return torch.cat([peak, mean], dim=1)


@dataclass(frozen=True)
class StateInputs:
    """What a state part may read, for B clips at one step."""

    saliency: torch.Tensor
    """(B, 1, h, w) fused map S, normalised."""
    volume: torch.Tensor
    """(B, C, h, w) feature volume V (bottom-up)."""
    flow: torch.Tensor | None = None
    """(B, 2, h, w) optical flow from the previous step, widths per step (zeros at the first step)."""
    fixation: torch.Tensor | None = None
    """(B, 2) the fixation the top-down pass used, normalised by the input (W, H); None at the first step."""
    prev_score: torch.Tensor | None = None
    """(B,) the previous accident score; None at the first step."""
    history: torch.Tensor | None = None
    """(B, :attr:`StateSpec.history_dim`) what ``change`` and ``past`` keep of the clip's earlier steps
    (``change``'s running sum of their :data:`CHANGE_OF` parts and count, then ``past``'s last steps' parts);
    None at the first step."""
    hazard: torch.Tensor | None = None
    """(B, 1, h, w) the hazard detector's probability per cell of G's grid (its own grid max-pooled to G's),
    for the ``hazard`` part; None for the states without it."""


def _grid_coords(h: int, w: int, device: torch.device) -> tuple[torch.Tensor, torch.Tensor]:
    ys = torch.linspace(-1.0, 1.0, h, device=device).view(1, 1, h, 1)
    xs = torch.linspace(-1.0, 1.0, w, device=device).view(1, 1, 1, w)
    return xs, ys


def _distribution(weights: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
    """(B, 1, h, w) non-negative weights -> (probabilities, total mass (B,))."""
    mass = weights.sum(dim=(1, 2, 3))
    return weights / mass.clamp(min=1e-8).view(-1, 1, 1, 1), mass


def _soft_argmax(p: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor, torch.Tensor]:
    """Mean x, y and std x, y of a (B, 1, h, w) distribution over [-1, 1]^2, each (B,)."""
    xs, ys = _grid_coords(p.shape[2], p.shape[3], p.device)
    mx, my = (p * xs).sum(dim=(1, 2, 3)), (p * ys).sum(dim=(1, 2, 3))
    sx = ((p * (xs - mx.view(-1, 1, 1, 1)) ** 2).sum(dim=(1, 2, 3))).clamp(min=0).sqrt()
    sy = ((p * (ys - my.view(-1, 1, 1, 1)) ** 2).sum(dim=(1, 2, 3))).clamp(min=0).sqrt()
    return mx, my, sx, sy


def _grid(x: torch.Tensor) -> torch.Tensor:
    """(B, 1, h, w) -> (B, 12) means over the 3x4 grid."""
    return F.adaptive_avg_pool2d(x, GRID).flatten(1)


def _pooled(inp: StateInputs) -> torch.Tensor:
    return attention_state(inp.saliency, inp.volume)


def _where(inp: StateInputs) -> torch.Tensor:
    p, _ = _distribution(inp.saliency.clamp(min=0))
    mx, my, sx, sy = _soft_argmax(p)
    share = _grid(p) * p.shape[2] * p.shape[3]  # mean 1 for a uniform map
    return torch.cat([torch.stack([mx, my, sx, sy], dim=1), share], dim=1)


def _flow_of(inp: StateInputs) -> torch.Tensor:
    """The step's flow (B, 2, h, w), zeros where there is none (the first step)."""
    s = inp.saliency
    return inp.flow if inp.flow is not None else torch.zeros((s.shape[0], 2, *s.shape[2:]), device=s.device)


def _motion(inp: StateInputs) -> torch.Tensor:
    s = inp.saliency
    flow = _flow_of(inp)
    div = divergence(flow)
    speed = flow.norm(dim=1, keepdim=True)
    p, _ = _distribution(s.clamp(min=0))
    weighted = torch.stack([(p * div).sum(dim=(1, 2, 3)), (p * flow[:, :1]).sum(dim=(1, 2, 3)),
                            (p * flow[:, 1:]).sum(dim=(1, 2, 3)), (p * speed).sum(dim=(1, 2, 3))], dim=1)
    looming, mass = _distribution(div.clamp(min=0) * s.clamp(min=0))
    lx, ly, _, _ = _soft_argmax(looming)
    mean_mass = mass / (s.shape[2] * s.shape[3])
    where_looming = torch.stack([lx, ly, torch.log1p(100.0 * mean_mass)], dim=1)
    return torch.cat([_grid(div), _grid(speed) * _FLOW_SCALE, weighted * _FLOW_SCALE, where_looming], dim=1)


def _windows(fixation: torch.Tensor | None, b: int, h: int, w: int, device: torch.device) -> list[torch.Tensor]:
    """(B, 1, h, w) 0/1 masks of :data:`GLANCE_RADII`'s square windows round ``fixation`` (B, 2) in [0, 1]
    (the map centre where it is None); each holds at least the fixation's cell."""
    centre = torch.full((b, 2), 0.5, device=device) if fixation is None else fixation.to(device).float().clamp(0, 1)
    ys = torch.arange(h, device=device).view(1, 1, h, 1) + 0.5
    xs = torch.arange(w, device=device).view(1, 1, 1, w) + 0.5
    cx, cy = (centre[:, 0] * w).view(-1, 1, 1, 1), (centre[:, 1] * h).view(-1, 1, 1, 1)
    return [(((xs - cx).abs() <= max(r * w, 0.5)) & ((ys - cy).abs() <= max(r * w, 0.5))).float()
            for r in GLANCE_RADII]


def _glance_at(inp: StateInputs, point: torch.Tensor | None) -> torch.Tensor:
    """``glance``'s six numbers in the windows round ``point`` (B, 2) in [0, 1] (None: the map centre)."""
    s = inp.saliency
    b, _, h, w = s.shape
    flow = _flow_of(inp)
    div = divergence(flow)
    small, large = _windows(point, b, h, w, s.device)

    def mean_in(x: torch.Tensor, mask: torch.Tensor) -> torch.Tensor:
        return (x * mask).sum(dim=(2, 3)) / mask.sum(dim=(2, 3)).clamp(min=1.0)  # (B, channels)

    frame_div, frame_flow = div.mean(dim=(2, 3)), flow.mean(dim=(2, 3))
    div_small = mean_in(div, small)
    salient = torch.log((mean_in(s.clamp(min=0), small) + 1e-3) / (s.clamp(min=0).mean(dim=(2, 3)) + 1e-3))
    return torch.cat([div_small, mean_in(div, large), div_small - frame_div,
                      (mean_in(flow, small) - frame_flow) * _FLOW_SCALE, salient], dim=1)


def _glance(inp: StateInputs) -> torch.Tensor:
    return _glance_at(inp, inp.fixation)


def hazard_peak(hazard: torch.Tensor) -> torch.Tensor:
    """(B, 1, h, w) the detector's map -> (B, 2) the (x, y) of its highest cell's centre in [0, 1]."""
    b, _, h, w = hazard.shape
    k = hazard.reshape(b, -1).argmax(dim=1)
    return torch.stack([((k % w).float() + 0.5) / w, ((k // w).float() + 0.5) / h], dim=1)


def _hazard(inp: StateInputs) -> torch.Tensor:
    if inp.hazard is None:
        raise ValueError("the hazard part reads the hazard detector's map (StateInputs.hazard), and none was given")
    peak = hazard_peak(inp.hazard.to(inp.saliency.device))
    return torch.cat([peak * 2.0 - 1.0, _glance_at(inp, peak)], dim=1)


def window_mean(x: torch.Tensor) -> torch.Tensor:
    """(B, C, h, w) maps -> their means over windows :data:`COURSE_WINDOW` of the width, centred on every cell."""
    k = max(1, int(round(COURSE_WINDOW * x.shape[-1]))) // 2 * 2 + 1  # odd, so each window is centred on its cell
    return F.avg_pool2d(x, k, stride=1, padding=k // 2, count_include_pad=False)


def course_map(flow: torch.Tensor) -> torch.Tensor:
    """(B, 2, h, w) flow in widths per step -> (B, 1, h, w) expansion on a collision course (``course``).

    Window means of the flow and its divergence (windows :data:`COURSE_WINDOW` of the width, at every cell);
    the expansion rate where the window's content heads within about :data:`COURSE_MISS` widths of the
    camera, zero where it contracts or slides past."""
    div, slide = window_mean(divergence(flow)), window_mean(flow).norm(dim=1, keepdim=True)
    expanding = div.clamp(min=0)
    miss = slide / (expanding / 2).clamp(min=1e-6)
    return expanding * torch.exp(-(miss / COURSE_MISS) ** 2)


def _course(inp: StateInputs) -> torch.Tensor:
    s = inp.saliency
    flow = _flow_of(inp)
    c = course_map(flow)
    q, mass = _distribution(c)
    cx, cy, _, _ = _soft_argmax(q)
    p, _ = _distribution(s.clamp(min=0))
    mean_mass = mass / (s.shape[2] * s.shape[3])
    summary = torch.stack([torch.log1p(100.0 * mean_mass), torch.log1p(100.0 * c.amax(dim=(1, 2, 3))), cx, cy,
                           torch.log1p(100.0 * (p * c).sum(dim=(1, 2, 3)))], dim=1)
    return torch.cat([torch.log1p(100.0 * _grid(c)), summary], dim=1)


# A carried part reads ``now`` (B, d + 1), this step's CHANGE_OF parts and a 1, and its segment of the
# history (None at a clip's first step) -> (its values, its segment of the next step's history).

def _change(now: torch.Tensor, history: torch.Tensor | None) -> tuple[torch.Tensor, torch.Tensor]:
    """This step's parts less the mean of the clip's earlier steps (zeros at the first step); ``history`` (B,
    d + 1) is their running sum and, last, their count."""
    base = now[:, :-1]
    if history is None:
        return torch.zeros_like(base), now
    history = history.to(now)
    total, count = history[:, :-1], history[:, -1:]
    return torch.where(count > 0, base - total / count.clamp(min=1.0), torch.zeros_like(base)), history + now


def _past(now: torch.Tensor, history: torch.Tensor | None) -> tuple[torch.Tensor, torch.Tensor]:
    """This step's parts less each of the previous :data:`PAST_LAGS` steps' (zeros for a step the clip has not
    had); ``history`` (B, L * (d + 1)) holds those steps' parts, each with whether the clip had it, most
    recent first."""
    b, d = now.shape[0], now.shape[1] - 1
    if history is None:
        history = torch.zeros((b, PAST_LAGS * (d + 1)), device=now.device)
    earlier = history.to(now).view(b, PAST_LAGS, d + 1)
    had = earlier[:, :, d:]
    diffs = torch.where(had > 0, now[:, None, :d] - earlier[:, :, :d], torch.zeros_like(earlier[:, :, :d]))
    return diffs.reshape(b, -1), torch.cat([now[:, None, :], earlier[:, :-1]], dim=1).reshape(b, -1)


def _gaze(inp: StateInputs) -> torch.Tensor:
    b, device = inp.saliency.shape[0], inp.saliency.device
    if inp.fixation is None:
        xy, has = torch.zeros((b, 2), device=device), torch.zeros((b, 1), device=device)
    else:
        xy, has = inp.fixation.to(device).float() * 2.0 - 1.0, torch.ones((b, 1), device=device)
    score = torch.zeros((b, 1), device=device) if inp.prev_score is None else inp.prev_score.view(b, 1).float()
    return torch.cat([xy, has, score.to(device)], dim=1)


_PART_FNS: dict[str, Callable[[StateInputs], torch.Tensor]] = {
    "pooled": _pooled, "where": _where, "motion": _motion, "gaze": _gaze, "glance": _glance,
    "course": _course, "hazard": _hazard}  # change and past: _CARRIED, through StateSpec.step
_PART_DIMS: dict[str, Callable[[int], int]] = {
    "pooled": lambda c: 2 * c, "where": lambda c: 4 + _CELLS, "motion": lambda c: 2 * _CELLS + 4 + 3,
    "gaze": lambda c: 4, "glance": lambda c: 6,
    "course": lambda c: _CELLS + 5, "hazard": lambda c: 8}
_PART_DIMS["change"] = lambda c: sum(_PART_DIMS[p](c) for p in CHANGE_OF)
_PART_DIMS["past"] = lambda c: PAST_LAGS * _PART_DIMS["change"](c)
#: The parts that carry a history from step to step, in the order their histories are concatenated: each
#: part's function and how many steps of ``now`` its segment holds.
_CARRIED: dict[str, tuple[Callable[[torch.Tensor, torch.Tensor | None], tuple[torch.Tensor, torch.Tensor]], int]] = {
    "change": (_change, 1), "past": (_past, PAST_LAGS)}
_NAMED = {"drive": ("pooled",), "drivex": DRIVEX_PARTS}


@dataclass(frozen=True)
class StateSpec:
    """A named observation: ``drive`` (SPEC §3 exactly), ``drivex``, or parts joined by ``+`` (a name
    among them stands for its parts: ``drivex+glance``)."""

    name: str = "drive"

    def __post_init__(self) -> None:
        self.parts  # noqa: B018 -- validates the name

    @property
    def parts(self) -> tuple[str, ...]:
        if self.name in _NAMED:
            return _NAMED[self.name]
        parts = [q for p in self.name.split("+") for q in _NAMED.get(p.strip(), (p.strip(),))]
        unknown = [p for p in parts if p not in _PART_DIMS]
        if unknown or not parts:
            raise ValueError(f"unknown state {self.name!r}: use drive, drivex or parts joined by '+' from "
                             f"{', '.join(_PART_DIMS)} (drive and drivex stand for their parts)")
        return tuple(p for p in ALL_PARTS if p in parts)  # canonical order

    @property
    def needs_motion(self) -> bool:
        return bool({"motion", "glance", "course", "change", "past", "hazard"} & set(self.parts))

    @property
    def needs_hazard(self) -> bool:
        """Whether the state reads the hazard detector's map (the ``hazard`` part)."""
        return "hazard" in self.parts

    def _carried_dims(self) -> dict[str, int]:
        step = _PART_DIMS["change"](0) + 1  # where + motion, and a count (change) or a flag (past)
        return {p: step * steps for p, (_, steps) in _CARRIED.items() if p in self.parts}

    @property
    def history_dim(self) -> int:
        """Length of the per-clip history the state carries from step to step (0: none, it is Markov in
        the step's inputs): ``change``'s running sum and count, then ``past``'s previous steps."""
        return sum(self._carried_dims().values())

    def step(self, inputs: StateInputs) -> tuple[torch.Tensor, torch.Tensor]:
        """The state (B, dim) of one step and the history (B, :attr:`history_dim`) for the clip's next step
        (``inputs.history`` with this step added). Each part is computed once, the ``where`` and ``motion``
        that ``change`` and ``past`` read included."""
        b, device = inputs.saliency.shape[0], inputs.saliency.device
        done = {p: _PART_FNS[p](inputs) for p in self.parts if p not in _CARRIED}
        carried = self._carried_dims()
        if not carried:
            return torch.cat(list(done.values()), dim=1), torch.zeros((b, 0), device=device)
        base = [done[p] if p in done else _PART_FNS[p](inputs) for p in CHANGE_OF]
        now = torch.cat([*base, base[0].new_ones((b, 1))], dim=1)
        segments = ((None,) * len(carried) if inputs.history is None
                    else inputs.history.split(list(carried.values()), dim=1))
        histories = []
        for p, segment in zip(carried, segments, strict=True):
            done[p], kept = _CARRIED[p][0](now, segment)
            histories.append(kept)
        return torch.cat([done[p] for p in self.parts], dim=1), torch.cat(histories, dim=1)

    def dim(self, channels: int = 64) -> int:
        """Length of the state vector for a ``channels``-deep feature volume."""
        return sum(_PART_DIMS[p](channels) for p in self.parts)

    def slices(self, channels: int = 64) -> dict[str, slice]:
        """Where each part lies in the state vector."""
        out, start = {}, 0
        for p in self.parts:
            out[p] = slice(start, start + _PART_DIMS[p](channels))
            start = out[p].stop
        return out

    def __call__(self, inputs: StateInputs) -> torch.Tensor:
        """The state (B, dim) of one step (:meth:`step` also gives the history for the next)."""
        return self.step(inputs)[0]


def state_dim(channels: int = 64, state: str = "drive") -> int:
    """Length of the state vector (128 for DRIVE's state with 64 channels)."""
    return StateSpec(state).dim(channels)
