"""The digital Butterworth low-pass and its zero-phase application, in NumPy.

What ``scipy.signal.butter(order, cutoff, fs=fs, output="sos")`` and ``scipy.signal.sosfiltfilt``
compute, written here because importing ``scipy.signal`` takes 0.5-1.1 s, paid by every process
that filters a motion (``nssjax run`` of a 20-frame clip runs in 4-6 s warm). SciPy stays the
reference the tests compare with (tests/test_butterworth.py).

Design: the analog prototype's poles ``-exp(i pi (2k - N + 1) / 2N)`` (no zeros) are scaled to
the prewarped cutoff ``4 tan(pi cutoff / fs)`` (bilinear transform at a sample rate of 2) and
mapped to the z-plane, ``z = (4 + s) / (4 - s)``; the N zeros at infinity land at ``z = -1``. Each
conjugate pair of poles is one second-order section ``(1, 2, 1) / (1, -2 Re p, |p|^2)``, a real
pole (odd N) one first-order section ``(1, 1, 0) / (1, -p, 0)``; the gain that makes the DC
response 1 goes into the first section.

Zero-phase filtering: the signal is extended at both ends by odd reflection (``2 x[0] - x[k]``),
run forwards through the cascade (direct form II transposed) from the state of a steady input
at its first value, then backwards the same way, and the extension cut off.
"""

from __future__ import annotations

import math

import numpy as np
from jaxtyping import Float

__all__ = ["butter_lowpass_sos", "sos_padlen", "sosfiltfilt"]


def butter_lowpass_sos(order: int, cutoff: float, fs: float) -> Float[np.ndarray, "S 6"]:
    """Second-order sections ``(b0, b1, b2, 1, a1, a2)`` of the order-``order`` digital Butterworth
    low-pass with its -3 dB point at ``cutoff`` Hz for a sampling rate of ``fs`` Hz (``0 < cutoff <
    fs / 2``; the caller checks); ``ceil(order / 2)`` sections."""
    N = int(order)
    warped = 4.0 * math.tan(math.pi * cutoff / fs)  # 2 fs' tan(pi Wn / fs') with fs' = 2, Wn = 2 cutoff / fs
    k = np.arange(-N + 1, N, 2)
    poles = -np.exp(1j * np.pi * k / (2 * N)) * warped
    pz = (4.0 + poles) / (4.0 - poles)
    sections = []
    pairs = pz[pz.imag > 1e-12 * np.abs(pz)]  # one pole of each conjugate pair
    for p in pairs[np.argsort(np.abs(pairs))]:
        sections.append([1.0, 2.0, 1.0, 1.0, -2.0 * p.real, abs(p) ** 2])
    if N % 2:
        real = pz[np.argmin(np.abs(pz.imag))].real
        sections.insert(0, [1.0, 1.0, 0.0, 1.0, -real, 0.0])
    sos = np.array(sections, dtype=np.float64)
    dc = np.prod(sos[:, 3:].sum(axis=1) / sos[:, :3].sum(axis=1))  # gain that makes H(1) = 1
    sos[0, :3] *= dc
    return sos


def sos_padlen(sos: Float[np.ndarray, "S 6"]) -> int:
    """SciPy's default padding of ``sosfiltfilt``: 3 x (2 sections + 1 - first-order sections)."""
    first_order = min(int(np.sum(sos[:, 2] == 0)), int(np.sum(sos[:, 5] == 0)))
    return 3 * (2 * sos.shape[0] + 1 - first_order)


def _steady_state(sos: np.ndarray) -> np.ndarray:
    """(S, 2): each section's direct form II transposed state for a unit step that has run forever
    (``scipy.signal.sosfilt_zi``): section s sees the step scaled by the DC gains before it."""
    zi = np.empty((sos.shape[0], 2))
    scale = 1.0
    for s, (b0, b1, b2, a0, a1, a2) in enumerate(sos):
        b = np.array([b0, b1, b2]) / a0
        a = np.array([1.0, a1 / a0, a2 / a0])
        # z1 and z2 with y = H(1) x for x = 1: z2 = b2 - a2 H, z1 = b1 - a1 H + z2
        H = b.sum() / a.sum()
        z2 = b[2] - a[2] * H
        z1 = b[1] - a[1] * H + z2
        zi[s] = scale * np.array([z1, z2])
        scale *= H
    return zi


def _sosfilt(sos: np.ndarray, x: np.ndarray, zi: np.ndarray) -> np.ndarray:
    """The cascade along axis 0 of ``x`` (T, M), from state ``zi`` (S, 2, M)."""
    y = x
    for s, (b0, b1, b2, _, a1, a2) in enumerate(sos):
        z1, z2 = zi[s, 0].copy(), zi[s, 1].copy()
        out = np.empty_like(y)
        for t in range(y.shape[0]):
            xt = y[t]
            yt = b0 * xt + z1
            z1 = b1 * xt - a1 * yt + z2
            z2 = b2 * xt - a2 * yt
            out[t] = yt
        y = out
    return y


def sosfiltfilt(sos: Float[np.ndarray, "S 6"], x: Float[np.ndarray, "T ..."], padlen: int) -> np.ndarray:
    """Zero-phase filtering of ``x`` along axis 0 by the cascade ``sos``, the signal extended by
    ``padlen`` frames of odd reflection at each end (``padlen < T``; the caller checks)."""
    x = np.asarray(x, dtype=np.float64)
    T = x.shape[0]
    flat = x.reshape(T, -1)
    if padlen > 0:
        head = 2.0 * flat[:1] - flat[padlen:0:-1]
        tail = 2.0 * flat[-1:] - flat[-2 : -padlen - 2 : -1]
        ext = np.concatenate([head, flat, tail])
    else:
        ext = flat
    zi = _steady_state(sos)[:, :, None]
    fwd = _sosfilt(sos, ext, zi * ext[0][None, None])
    back = _sosfilt(sos, fwd[::-1], zi * fwd[-1][None, None])[::-1]
    return back[padlen : padlen + T].reshape(x.shape)
