"""Log a stream of :class:`~drivex.explain.records.ExplanationRecord` to Rerun.

One :class:`ExplanationLogger` per explained video, one :meth:`~ExplanationLogger.log_record` per agent
step. Entity layout (see :mod:`viewers.blueprint`)::

    video/frame                          JPEG frame (draw order 0)
    video/attention/{bottom_up,top_down,fused}
                                         colourised low-res maps (JPEG), stretched over the frame by a
                                         static Transform3D scale, opacity 0.5, draw order 1
    video/attention/detector             the hazard detector's map, likewise (runs whose state has the hazard part)
    video/fixation/predicted             the agent's fixation (Points2D)
    video/fixation/ground_truth          the human fixation, only for steps that have one
    video/hazard                         box of the accident's cause, when known
    score/accident                       accident score per step
    score/threshold                      constant alarm threshold (there is no vertical-line primitive)
    score/accident_time                  one diamond at the ground-truth time of accident
    score/first_alarm                    one triangle at the first score >= threshold
    score/members/<k>                    an ensemble's member k's own score (the accident score is their mean)
    domain/shift                         how unlike the run's training inputs the frame is (runs with a domain model)
    domain/warn                          the level above which a clip counts as far outside training
    events                               text log of those two events

Timelines ``frame`` (source-video frame index) and ``time`` (seconds) are set once per step.
"""

from __future__ import annotations

import contextlib
import math
import warnings
from collections.abc import Iterable
from pathlib import Path
from types import TracebackType

import numpy as np
import rerun as rr

from drivex.explain.records import DOMAIN_SHIFT_WARN, ExplanationRecord, GroundTruth
from drivex.io.atomic import atomic_path
from viewers import blueprint as bp
from viewers.colormap import GROUND_TRUTH_COLOR, HAZARD_COLOR, PREDICTED_COLOR, colorize, encode_jpeg

DEFAULT_THRESHOLD = 0.5
APP_ID = "drivex_explain"
MAP_OPACITY = 0.5
LIVE_FLUSH_TIMEOUT_S = 10.0
"""How long close() waits for a live viewer before giving up on it (the file is written regardless)."""

SCORE_COLOR = (230, 60, 60)
THRESHOLD_COLOR = (150, 150, 150)
ACCIDENT_COLOR = (255, 170, 0)
ALARM_COLOR = (80, 160, 255)
DOMAIN_COLOR = (170, 110, 230)
MEMBER_COLOR = (240, 160, 160)


def grpc_url(addr: str) -> str:
    """``HOST:PORT`` (or a full ``rerun+http://...`` URL) to the URL a gRPC sink connects to."""
    if "://" in addr:
        return addr
    return f"rerun+http://{addr}/proxy"


def summarize_scores(times_s: Iterable[float], scores: Iterable[float], threshold: float = DEFAULT_THRESHOLD,
                     toa_s: float | None = None) -> dict:
    """First alarm, maximum score and time-to-accident of one score curve.

    The first alarm is the first step with ``score >= threshold``. ``tta_s = max(toa_s - first_alarm_s, 0)``
    (DRIVE's convention: an alarm after the accident anticipates nothing), None when there is no alarm or
    no known time of accident.
    """
    t = np.asarray(list(times_s), dtype=np.float64)
    s = np.asarray(list(scores), dtype=np.float64)
    if t.shape != s.shape:
        raise ValueError(f"{t.shape[0]} times but {s.shape[0]} scores")
    out: dict = {"steps": int(s.size), "threshold": float(threshold), "first_alarm_s": None,
                 "first_alarm_step": None, "max_score": None, "max_score_s": None,
                 "toa_s": None if toa_s is None else float(toa_s), "tta_s": None}
    if s.size == 0:
        return out
    k = int(np.argmax(s))
    out["max_score"], out["max_score_s"] = float(s[k]), float(t[k])
    alarms = np.flatnonzero(s >= threshold)
    if alarms.size:
        out["first_alarm_step"] = int(alarms[0])
        out["first_alarm_s"] = float(t[alarms[0]])
        if toa_s is not None:
            out["tta_s"] = max(float(toa_s) - out["first_alarm_s"], 0.0)
    return out


def summary(records: Iterable[ExplanationRecord], threshold: float = DEFAULT_THRESHOLD,
            toa_s: float | None = None) -> dict:
    """:func:`summarize_scores` of a record stream (first alarm, max score, TTA)."""
    pairs = [(r.time_s, r.score) for r in records]
    return summarize_scores([p[0] for p in pairs], [p[1] for p in pairs], threshold, toa_s)


class ExplanationLogger:
    """Write explanation records to an ``.rrd`` file and/or a live Rerun viewer.

    Args:
        rrd_path: recording file; written to a temporary file beside it and renamed on a clean
            :meth:`close` (an error inside the ``with`` block leaves any old file untouched).
        spawn: also start a native viewer and stream to it.
        connect: also stream to a running viewer at ``HOST:PORT`` or a ``rerun+http://.../proxy`` URL.
        ground_truth: time of accident of the clip, if known (drawn on the score timeline).
        threshold: alarm threshold drawn on the score timeline and used by :meth:`summary`.
        jpeg_quality: JPEG quality of the frames (maps are tiny and use 90).
        recording_name: shown in the viewer's recording list (default: the file name).
        detector: the records carry the hazard detector's map (a run whose state has the ``hazard`` part):
            the layout gets a fourth map view for it.

    Uses its own :class:`rerun.RecordingStream`, so several loggers can live in one process.
    """

    def __init__(self, rrd_path: str | Path | None = None, *, spawn: bool = False, connect: str | None = None,
                 ground_truth: GroundTruth | None = None, threshold: float = DEFAULT_THRESHOLD,
                 jpeg_quality: int = 80, recording_name: str | None = None, detector: bool = False):
        if rrd_path is None and not spawn and connect is None:
            raise ValueError("ExplanationLogger needs an rrd_path, spawn=True or connect=ADDR")
        if spawn and connect is not None:
            raise ValueError("spawn and connect are exclusive")
        self.threshold = float(threshold)
        self.toa_s = None if ground_truth is None else ground_truth.toa_s
        self.jpeg_quality = int(jpeg_quality)
        self.detector = bool(detector)
        self.path = None if rrd_path is None else Path(rrd_path)
        self._times: list[float] = []
        self._scores: list[float] = []
        self._shifts: list[float] = []
        self._member_scores: list[tuple[float, ...]] = []
        self._frame_size: tuple[int, int] | None = None
        self._map_size: tuple[int, int] | None = None
        self._gt_shown = self._hazard_shown = False
        self._alarm_logged = self._toa_logged = False
        self._closed = False
        self._live = spawn or connect is not None

        self._stack = contextlib.ExitStack()
        self.rec = rr.RecordingStream(APP_ID, send_properties=True)
        sinks: list = []
        if self.path is not None:
            tmp = self._stack.enter_context(atomic_path(self.path))
            sinks.append(rr.FileSink(str(tmp)))
        if spawn:
            self.rec.spawn(connect=False)
            sinks.append(rr.GrpcSink())
        elif connect is not None:
            sinks.append(rr.GrpcSink(grpc_url(connect)))
        self.rec.set_sinks(*sinks, default_blueprint=bp.explanation_blueprint(detector))
        name = recording_name or (self.path.stem if self.path is not None else None)
        if name:
            self.rec.send_recording_name(name)
        self._log_styles()

    # -- static content ------------------------------------------------------------------------------

    def _log_styles(self) -> None:
        log = self.rec.log
        log(f"{bp.SCORE}/accident", rr.SeriesLines(names="accident score", colors=SCORE_COLOR, widths=2.5),
            static=True)
        log(f"{bp.SCORE}/threshold", rr.SeriesLines(names=f"threshold {self.threshold:g}",
                                                    colors=THRESHOLD_COLOR, widths=1.0), static=True)
        log(f"{bp.SCORE}/accident_time", rr.SeriesPoints(names="accident (ground truth)", colors=ACCIDENT_COLOR,
                                                         markers="Diamond", marker_sizes=8.0), static=True)
        log(f"{bp.SCORE}/first_alarm", rr.SeriesPoints(names="first alarm", colors=ALARM_COLOR, markers="Up",
                                                       marker_sizes=8.0), static=True)
        log(f"{bp.DOMAIN}/shift", rr.SeriesLines(names="domain shift", colors=DOMAIN_COLOR, widths=2.0), static=True)
        log(f"{bp.DOMAIN}/warn", rr.SeriesLines(names=f"unlike training above {DOMAIN_SHIFT_WARN:g}",
                                                colors=THRESHOLD_COLOR, widths=1.0), static=True)

    def _log_geometry(self, frame_hw: tuple[int, int], map_hw: tuple[int, int]) -> None:
        """Static scale that stretches each (h, w) map over the (H, W) frame, logged on the first step."""
        (fh, fw), (mh, mw) = frame_hw, map_hw
        for m in bp.map_names(self.detector):
            self.rec.log(bp.map_path(m), rr.Transform3D(scale=[fw / mw, fh / mh, 1.0]), static=True)
        self._frame_size, self._map_size = frame_hw, map_hw

    # -- per step ------------------------------------------------------------------------------------

    def log_record(self, r: ExplanationRecord) -> None:
        """Log one agent step: frame, three maps, fixations, hazard box and score."""
        if self._closed:
            raise RuntimeError("ExplanationLogger is closed")
        frame_hw = tuple(r.frame.shape[:2])
        map_hw = tuple(np.shape(r.fused))
        if self._frame_size is None:
            self._log_geometry(frame_hw, map_hw)
        elif (frame_hw, map_hw) != (self._frame_size, self._map_size):
            raise ValueError(f"step {r.step}: frame/map size changed from {self._frame_size}/{self._map_size} "
                             f"to {frame_hw}/{map_hw}")
        rec = self.rec
        rec.set_time("frame", sequence=int(r.frame_index))
        rec.set_time("time", duration=float(r.time_s))

        rec.log(bp.FRAME, rr.EncodedImage(contents=encode_jpeg(r.frame, self.jpeg_quality),
                                          media_type="image/jpeg", draw_order=0.0))
        for m in bp.map_names(self.detector):
            if getattr(r, m) is not None:
                rec.log(bp.map_path(m), rr.EncodedImage(contents=encode_jpeg(colorize(getattr(r, m)), 90),
                                                        media_type="image/jpeg", opacity=MAP_OPACITY,
                                                        draw_order=1.0, magnification_filter="Linear"))
        radius = max(4.0, min(frame_hw) / 45.0)
        rec.log(bp.PREDICTED, rr.Points2D([r.fixation_video_xy], colors=PREDICTED_COLOR, radii=radius,
                                          labels="agent", show_labels=True, draw_order=10.0))
        self._gt_shown = self._log_optional(
            bp.GROUND_TRUTH, self._gt_shown, r.gt_fixation_video_xy,
            lambda xy: rr.Points2D([xy], colors=GROUND_TRUTH_COLOR, radii=radius, labels="human",
                                   show_labels=True, draw_order=11.0))
        self._hazard_shown = self._log_optional(
            bp.HAZARD, self._hazard_shown, r.hazard_box,
            lambda b: rr.Boxes2D(array=[b], array_format=rr.Box2DFormat.XYXY, colors=HAZARD_COLOR,
                                 labels="hazard", draw_order=5.0))
        self._log_score(r)

    def _log_optional(self, path: str, shown: bool, value, make) -> bool:
        """Log ``make(value)``; when ``value`` is None clear what an earlier step left (else log nothing)."""
        if value is not None:
            self.rec.log(path, make(value))
            return True
        if shown:
            self.rec.log(path, rr.Clear(recursive=False))
        return False

    def _log_score(self, r: ExplanationRecord) -> None:
        score = float(r.score)
        rec = self.rec
        rec.log(f"{bp.SCORE}/accident", rr.Scalars(score))
        rec.log(f"{bp.SCORE}/threshold", rr.Scalars(self.threshold))
        if not self._alarm_logged and score >= self.threshold:
            rec.log(f"{bp.SCORE}/first_alarm", rr.Scalars(score))
            rec.log(bp.EVENTS, rr.TextLog(f"first alarm at {r.time_s:.2f} s (score {score:.2f})", level="WARN"))
            self._alarm_logged = True
        if (not self._toa_logged and self.toa_s is not None and math.isfinite(self.toa_s)
                and self.toa_s >= 0 and r.time_s >= self.toa_s - 1e-9):
            rec.log(f"{bp.SCORE}/accident_time", rr.Scalars(score))
            rec.log(bp.EVENTS, rr.TextLog(f"accident (ground truth) at {self.toa_s:.2f} s", level="ERROR"))
            self._toa_logged = True
        self._times.append(float(r.time_s))
        self._scores.append(score)
        if r.member_scores:
            if not self._member_scores:  # an ensemble: style its members' lines once, on its first step
                for k in range(1, len(r.member_scores) + 1):
                    rec.log(f"{bp.SCORE}/members/{k}", rr.SeriesLines(names=f"member {k}", colors=MEMBER_COLOR,
                                                                      widths=1.0), static=True)
            for k, v in enumerate(r.member_scores, start=1):
                rec.log(f"{bp.SCORE}/members/{k}", rr.Scalars(float(v)))
            self._member_scores.append(tuple(float(v) for v in r.member_scores))
        if r.domain_shift is not None:
            rec.log(f"{bp.DOMAIN}/shift", rr.Scalars(float(r.domain_shift)))
            rec.log(f"{bp.DOMAIN}/warn", rr.Scalars(DOMAIN_SHIFT_WARN))
            self._shifts.append(float(r.domain_shift))

    # -- end -----------------------------------------------------------------------------------------

    def summary(self) -> dict:
        """:func:`summarize_scores` of the steps logged so far, with their mean ``domain_shift`` (None
        when the run has no domain model); for an ensemble also each member's highest score
        (``member_max_scores``)."""
        out = summarize_scores(self._times, self._scores, self.threshold, self.toa_s)
        out["domain_shift"] = float(np.mean(self._shifts)) if self._shifts else None
        if self._member_scores:
            out["member_max_scores"] = [float(v) for v in np.max(self._member_scores, axis=0)]
        return out

    def close(self, _exc: BaseException | None = None) -> None:
        """Flush and disconnect; the ``.rrd`` file appears under its name only now (and only without error).

        An unreachable live viewer is a warning, not an error: the file is still written.
        """
        if self._closed:
            return
        self._closed = True
        try:
            try:
                self.rec.flush(timeout_sec=LIVE_FLUSH_TIMEOUT_S if self._live else 1e38)
            except RuntimeError as e:
                if not self._live:
                    raise
                warnings.warn(f"live Rerun viewer: {e}", RuntimeWarning, stacklevel=2)
            self.rec.disconnect()
        except BaseException as e:
            _exc = _exc or e
            raise
        finally:
            if _exc is None:
                self._stack.close()
            else:
                self._stack.__exit__(type(_exc), _exc, _exc.__traceback__)

    def __enter__(self) -> ExplanationLogger:
        return self

    def __exit__(self, exc_type: type[BaseException] | None, exc: BaseException | None,
                 tb: TracebackType | None) -> None:
        self.close(exc)


def log_records(records: Iterable[ExplanationRecord], rrd_path: str | Path | None = None, **kwargs) -> dict:
    """Log a whole stream with one :class:`ExplanationLogger`; return its :meth:`~ExplanationLogger.summary`."""
    with ExplanationLogger(rrd_path, **kwargs) as logger:
        for r in records:
            logger.log_record(r)
    return logger.summary()
