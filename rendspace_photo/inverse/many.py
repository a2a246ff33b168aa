"""Fit many targets against one space: a directory of photographs, the frames of a video.

One call, :func:`fit_many`, takes the targets as an iterable — decoded one at a time by the
caller's reader (:func:`rendspace_photo.ingest.target.iter_targets` for files,
:func:`~rendspace_photo.ingest.target.video_targets` for a video's frames), so a video streams:
each frame is decoded, fitted and released before the next. What every target shares is done
once: the options are checked before the first target is read, a mask file is read once, the
space without ``leave_out`` lights is built once, and the Gram matrices (paper §7,
``G_ij = I_i · I_j``) are computed once — the space's cached ones for an unmasked fit, one pass
with the mask's pixel weights for a masked one — so each further target costs its right-hand
sides ``b = Aᵀ W t`` (one pass) and a ``k × k`` solve. A target with NaN/Inf or clipped pixels
has its own pixel weights and its own Gram pass.

Each target's warnings (its decode's, its fit's, and any :class:`~rendspace_photo.errors.
RendspaceWarning` raised while it was read and fitted) stay with it; a warning raised when the
reader ends (a truncated video) belongs to the batch.
"""
from __future__ import annotations

import time
from collections.abc import Callable, Iterable, Sequence
from dataclasses import dataclass, field
from pathlib import Path

from ..errors import collect_warnings
from .fit import (FitResult, _cached_gram, _check_options, _fit_job, _validate,
                  _with_left_out, _without, read_mask)
from .normal import gram_pass
from .target import TargetImage

__all__ = ["TargetFit", "FitBatch", "fit_many"]


@dataclass
class TargetFit:
    """One target's fit.

    Attributes
    ----------
    label : str
        The target's name: the label given with it, else its file (``info['path']``) and, for a
        video frame, ``#frame``; else its index in the batch.
    result : FitResult
        The fit (without its target image unless ``keep_targets``: ``result.residual`` needs it).
    info : dict or None
        How the target was decoded (:attr:`TargetImage.info`; a video frame's ``frame`` and
        ``time``); ``None`` for an array.
    warnings : list of str
        This target's warnings: its decode's and its fit's, in order, each once.
    extra : dict or None
        What ``also`` returned for it.
    seconds : float
        Wall time of its fit (and of ``also``) [s], not of its decode.
    """

    label: str
    result: FitResult
    info: dict | None
    warnings: list[str]
    extra: dict | None = None
    seconds: float = 0.0


@dataclass
class FitBatch:
    """The fits of :func:`fit_many`, in the order of the targets, and the batch's own warnings
    (raised when the reader ended, not while one target was read)."""

    fits: list[TargetFit]
    warnings: list[str] = field(default_factory=list)


def _label(item, index: int) -> tuple[str, object]:
    if isinstance(item, tuple) and len(item) == 2 and isinstance(item[0], (str, Path)):
        return str(item[0]), item[1]
    info = item.info if isinstance(item, TargetImage) else None
    if info and info.get("path"):
        frame = info.get("frame")
        return str(info["path"]) + ("" if frame is None else f"#{frame}"), item
    return str(index), item


def _unique(messages: Iterable[str]) -> list[str]:
    out: list[str] = []
    for m in messages:
        if m not in out:
            out.append(m)
    return out


def fit_many(space, targets: Iterable, *, mode: str = "scalar", nonneg: bool = False,
             bounds=None, ridge: float = 0.0, mask=None, robust: str | None = None,
             max_iter: int = 20, tol: float = 1e-6, leave_out: Sequence[str] = (),
             also: Callable[[TargetImage, FitResult], dict | None] | None = None,
             keep_targets: bool = False) -> FitBatch:
    """Fit every target of ``targets`` with the options of :func:`~rendspace_photo.inverse.fit`.

    Parameters
    ----------
    space : RenderingSpace
        In memory or lazy (:func:`rendspace_photo.load_space`).
    targets : iterable
        ``(H, W, C)`` arrays, :class:`TargetImage` objects or ``(label, target)`` pairs; read one
        at a time (a generator streams: only the current target is held).
    mode, nonneg, bounds, ridge, mask, robust, max_iter, tol, leave_out : optional
        As for :func:`~rendspace_photo.inverse.fit`; checked before the first target is read.
        ``mask`` (an array or a file) applies to every target.
    also : callable, optional
        ``also(target, result)`` for each target after its fit (the target as a
        :class:`TargetImage`): a dict kept as :attr:`TargetFit.extra` (the CLI's sun recovery).
    keep_targets : bool, optional
        Keep each target image in its result (for ``result.residual``); memory: one image per
        target. By default only the weights and the diagnostics are kept.

    Returns
    -------
    FitBatch

    Raises
    ------
    InputError, ShapeError, FormatError
        A bad option (before any target is read), or the first target that cannot be read or
        fitted (nothing is returned for the others).
    """
    _check_options(space, mode=mode, nonneg=nonneg, bounds=bounds, ridge=ridge, robust=robust)
    if isinstance(mask, (str, Path)):
        mask = read_mask(mask)
    full, sub = space, (_without(space, leave_out) if leave_out else space)
    options = dict(mode=mode, nonneg=nonneg, bounds=bounds, ridge=ridge, mask=mask,
                   robust=robust, max_iter=max_iter, tol=tol)
    masked_gram = None      # the Gram matrices for the mask's weights, once
    fits: list[TargetFit] = []
    it = iter(targets)
    while True:
        with collect_warnings() as caught:
            item = next(it, StopIteration)
            if item is StopIteration:
                break
            label, target = _label(item, len(fits))
            t0 = time.perf_counter()
            job = _validate(sub, target, **options)
            if job.plain:
                gram = _cached_gram(sub, mode)
            elif mask is not None and not (job.bad or job.clipped):
                if masked_gram is None:
                    masked_gram = [p.G for p in gram_pass(mode, sub.basis, None, job.w)]
                gram = masked_gram
            else:
                gram = None
            res = _fit_job(sub, job, gram=gram)
            if leave_out:
                res = _with_left_out(res, full, leave_out)
            extra = None
            if also is not None:
                extra = also(target if isinstance(target, TargetImage) else
                             TargetImage(job.target, {}), res)
            seconds = time.perf_counter() - t0
            if not keep_targets:
                res._target = res._image = None
        res.warnings = _unique([*res.warnings, *caught])
        fits.append(TargetFit(label, res, res.target_info, res.warnings, extra, seconds))
    # what the reader's last call warned (a truncated video) belongs to the batch
    return FitBatch(fits, _unique(caught))
