"""Zero-phase Butterworth low-pass filtering of joint positions and joint rotations over time.

Frames are fitted independently, so per-frame postures jitter; the field's default remedy is
a Butterworth low-pass run forwards and backwards (zero phase lag), 4th order, cut off at 6 Hz.

Vocabulary: ``fs`` is the frame rate (Hz), ``cutoff`` the filter's cutoff (Hz, below the
Nyquist frequency ``fs / 2``), ``order`` the order of the Butterworth filter
(``scipy.signal.butter(order, cutoff, fs=fs)``), run once each way as ``scipy.signal.sosfiltfilt``
does (both computed by ``sequence.butterworth``, which imports in no time; SciPy is the tests'
reference). The result's gain is the square of that filter's, so it has
twice the order and no phase:

    gain(f) = 1 / (1 + (tan(pi f / fs) / tan(pi cutoff / fs)) ** (2 * order))

which is 1/2 (-6 dB) at the cutoff. (Winter's "4th-order zero-lag" filter of biomechanics is
``order=2`` here.) The signal is extended at both ends by odd reflection (which continues a
straight line exactly) over six periods of the cutoff, ``6 fs / cutoff`` frames, or SciPy's
default padding if that is longer, but never more than the sequence has (SciPy's default alone
leaves start-up transients). A sequence needs more frames than SciPy's padding: ``min_frames(order)``
(16 for order 4); shorter ones raise InvalidInputError (the edge transients would be as large as
the signal). Measured: experiments/results/design_notes.md, section "sequence.filtering".

Rotations: quaternions ``(T, ..., 4)`` in (w, x, y, z) order, made sign-continuous along time
(``nssjax.kinematics.rotations.quaternion_continuity``), are filtered component by component
and renormalized. On the short arcs a low-pass averages over, this differs from filtering in
the log map only by terms of third order in the angular spread; unlike Euler angles it has no
gimbal lock and no 360 wraps, and sign flips in the input (q and -q are the same rotation)
have no effect.
"""

from __future__ import annotations

import math
import numbers

import numpy as np
from jaxtyping import Float

from ..errors import InvalidInputError
from ..kinematics.rotations import matrix_to_quaternion, quaternion_continuity, quaternion_to_matrix
from .butterworth import butter_lowpass_sos, sos_padlen, sosfiltfilt
from .settings import DEFAULT_ORDER

__all__ = ["DEFAULT_CUTOFF_HZ", "DEFAULT_ORDER", "lowpass", "lowpass_quaternions", "lowpass_rotations", "min_frames"]

DEFAULT_CUTOFF_HZ = 6.0
_PAD_PERIODS = 6  # padding in periods of the cutoff: the filter's start-up transient dies out inside it


def _check_order(order) -> int:
    if isinstance(order, bool) or not isinstance(order, numbers.Integral) or order < 1:
        raise InvalidInputError(f"order must be a positive integer (the Butterworth filter's order), got {order!r}")
    return int(order)


def _padding(sos: np.ndarray, T: int, fs: float, cutoff: float) -> int:
    """Six periods of the cutoff or SciPy's default, whichever is longer, within the sequence."""
    return min(T - 1, max(sos_padlen(sos), math.ceil(_PAD_PERIODS * fs / cutoff)))


def min_frames(order: int = DEFAULT_ORDER) -> int:
    """The fewest frames the filters accept at this order: the padding plus one (16 for order 4)."""
    return sos_padlen(butter_lowpass_sos(_check_order(order), 0.25, 2.0)) + 1


def _design(fs, cutoff, order) -> np.ndarray:
    order = _check_order(order)
    for name, value in (("fs", fs), ("cutoff", cutoff)):
        if isinstance(value, bool) or not isinstance(value, numbers.Real) or not (math.isfinite(value) and value > 0):
            raise InvalidInputError(f"{name} must be a positive number of Hz, got {value!r}")
    nyquist = fs / 2
    if cutoff >= nyquist:
        raise InvalidInputError(
            f"cutoff {cutoff:g} Hz must be below the Nyquist frequency {nyquist:g} Hz (half the frame rate "
            f"fs = {fs:g} Hz); lower the cutoff or give the sequence's real frame rate"
        )
    return butter_lowpass_sos(order, cutoff, fs)


def _frames_check(x: np.ndarray, name: str, order: int) -> None:
    T = x.shape[0]
    need = min_frames(order)
    if T < need:
        raise InvalidInputError(
            f"{name} has {T} frames; a zero-phase Butterworth filter of order {order} needs at least {need} "
            f"(its padding is {need - 1} frames); lower the order (order 2 needs {min_frames(2)}, "
            f"order 1 {min_frames(1)}) or leave such a short sequence unfiltered"
        )
    bad = ~np.isfinite(x).reshape(T, -1).all(axis=1)
    if np.any(bad):
        idx = np.flatnonzero(bad)
        shown = ", ".join(map(str, idx[:10])) + (", ..." if idx.size > 10 else "")
        raise InvalidInputError(
            f"{name} has NaN or infinite values in {idx.size} of {T} frames ({shown}); fill or drop those "
            "frames first (a filter would spread them over the whole sequence)"
        )


def _as_float(x, name: str) -> tuple[np.ndarray, type]:
    try:
        arr = np.asarray(x)
        out = np.float32 if arr.dtype == np.float32 else np.float64
        return arr.astype(np.float64), out
    except (TypeError, ValueError) as exc:
        raise InvalidInputError(f"{name} must be a numeric array, got {type(x).__name__}") from exc


def lowpass(
    x: Float[np.ndarray, "T ..."],
    fs: float,
    *,
    cutoff: float = DEFAULT_CUTOFF_HZ,
    order: int = DEFAULT_ORDER,
    axis: int = 0,
) -> Float[np.ndarray, "T ..."]:
    """Zero-phase Butterworth low-pass of ``x`` along ``axis`` (time), e.g. joint positions ``(T, J, 3)``.

    >>> t = np.arange(200) / 100.0
    >>> y = lowpass(np.sin(2 * np.pi * t), fs=100.0)  # 1 Hz passes, 6 Hz cutoff
    >>> bool(np.abs(y - np.sin(2 * np.pi * t)).max() < 1e-3)
    True
    """
    sos = _design(fs, cutoff, order)
    arr, out = _as_float(x, "x")
    if arr.ndim == 0:
        raise InvalidInputError("x must have a time axis, got a scalar")
    ax = axis % arr.ndim
    moved = np.moveaxis(arr, ax, 0)
    _frames_check(moved, "x", order)
    y = sosfiltfilt(sos, moved, _padding(sos, moved.shape[0], fs, cutoff))
    return np.moveaxis(y, 0, ax).astype(out)


def lowpass_quaternions(
    q: Float[np.ndarray, "T ... 4"],
    fs: float,
    *,
    cutoff: float = DEFAULT_CUTOFF_HZ,
    order: int = DEFAULT_ORDER,
) -> Float[np.ndarray, "T ... 4"]:
    """Zero-phase low-pass of rotations given as quaternions (w, x, y, z), time first.

    Signs are made continuous first, so the result is sign-continuous as well (it does not
    keep ``w >= 0``); each result is a unit quaternion.
    """
    arr, out = _as_float(q, "q")
    if arr.ndim < 2 or arr.shape[-1] != 4:
        raise InvalidInputError(f"q must have shape (T, ..., 4) (quaternions w, x, y, z over time), got {arr.shape}")
    sos = _design(fs, cutoff, order)
    _frames_check(arr, "q", order)
    n = np.linalg.norm(arr, axis=-1, keepdims=True)
    if np.any(n < 1e-12):
        raise InvalidInputError(f"q has {int(np.count_nonzero(n < 1e-12))} zero-length quaternions")
    cont = quaternion_continuity(arr / n)
    y = sosfiltfilt(sos, cont, _padding(sos, cont.shape[0], fs, cutoff))
    norm = np.linalg.norm(y, axis=-1, keepdims=True)
    if np.any(norm < 0.5):
        frames = np.unique(np.nonzero(norm[..., 0] < 0.5)[0])
        raise InvalidInputError(
            f"rotations turn too fast for a {cutoff:g} Hz cutoff at {fs:g} Hz in frames {frames[:10].tolist()} "
            "(the filtered quaternions nearly cancel); check the frame rate or raise the cutoff"
        )
    return (y / norm).astype(out)


def lowpass_rotations(
    R: Float[np.ndarray, "T ... 3 3"],
    fs: float,
    *,
    cutoff: float = DEFAULT_CUTOFF_HZ,
    order: int = DEFAULT_ORDER,
) -> Float[np.ndarray, "T ... 3 3"]:
    """Zero-phase low-pass of rotation matrices, time first, through ``lowpass_quaternions``."""
    arr, out = _as_float(R, "R")
    if arr.ndim < 3 or arr.shape[-2:] != (3, 3):
        raise InvalidInputError(f"R must have shape (T, ..., 3, 3) (rotation matrices over time), got {arr.shape}")
    _design(fs, cutoff, order)
    _frames_check(arr, "R", order)
    q = lowpass_quaternions(matrix_to_quaternion(arr), fs, cutoff=cutoff, order=order)
    return quaternion_to_matrix(q).astype(out)
