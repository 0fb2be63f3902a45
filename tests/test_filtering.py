"""Zero-phase Butterworth filtering: the analytic response, rotations, bad input."""

from __future__ import annotations

import numpy as np
import pytest
from scipy import signal
from scipy.spatial.transform import Rotation

import nssjax
from nssjax.kinematics.rotations import matrix_to_quaternion, quaternion_to_matrix, rotvec_to_matrix
from nssjax.sequence import lowpass, lowpass_quaternions, lowpass_rotations, min_frames

FS = 100.0


def _fit_sinusoid(t, y, f):
    """Amplitude and phase (radians) of the f-Hz component of y by least squares."""
    A = np.stack([np.sin(2 * np.pi * f * t), np.cos(2 * np.pi * f * t), np.ones_like(t)], -1)
    (s, c, _), *_ = np.linalg.lstsq(A, y, rcond=None)
    return np.hypot(s, c), np.arctan2(c, s)


def _analytic_gain(f, fs, cutoff, order):
    """Forward-backward digital Butterworth (bilinear transform): |H|^2."""
    return 1.0 / (1.0 + (np.tan(np.pi * f / fs) / np.tan(np.pi * cutoff / fs)) ** (2 * order))


def test_passband_sinusoid_keeps_amplitude_and_phase():
    t = np.arange(1000) / FS
    for f in (0.5, 1.0, 2.0, 3.0):
        x = 40.0 * np.sin(2 * np.pi * f * t + 0.3)
        y = lowpass(x, FS)
        amp, phase = _fit_sinusoid(t, y, f)
        assert abs(amp / 40.0 - 1) < 0.01
        assert abs(phase - 0.3) < 1e-3  # zero phase lag (a causal 4th-order filter lags ~20 deg at 1 Hz)
        lag = np.argmax(signal.correlate(y, x, mode="full")) - (len(x) - 1)
        assert lag == 0
    causal = signal.sosfilt(signal.butter(4, 6.0, fs=FS, output="sos"), 40.0 * np.sin(2 * np.pi * t + 0.3))
    assert abs(_fit_sinusoid(t[200:], causal[200:], 1.0)[1] - 0.3) > 0.2  # the test can tell a lag


@pytest.mark.parametrize("order", [2, 4])
def test_response_is_the_squared_butterworth(order):
    t = np.arange(2000) / FS
    interior = slice(300, -300)  # away from the edge transients
    for f in (4.0, 6.0, 9.0, 12.0, 20.0):
        x = np.sin(2 * np.pi * f * t)
        amp, phase = _fit_sinusoid(t[interior], lowpass(x, FS, order=order)[interior], f)
        expected = _analytic_gain(f, FS, 6.0, order)
        _, h = signal.sosfreqz(signal.butter(order, 6.0, fs=FS, output="sos"), worN=[f], fs=FS)
        assert expected == pytest.approx(abs(h[0]) ** 2, rel=1e-9)  # two independent statements of it
        assert amp == pytest.approx(expected, rel=2e-3, abs=1e-5)
        if expected > 1e-3:
            assert abs(phase) < 1e-3
    assert _analytic_gain(12.0, FS, 6.0, 4) < 0.003  # an octave above: attenuated ~50 dB


def test_positions_shape_axis_and_dtype():
    rng = np.random.default_rng(0)
    t = np.arange(300) / FS
    clean = np.sin(2 * np.pi * 1.5 * t)[:, None, None] * rng.normal(size=(1, 5, 3)) * 100
    noisy = clean + rng.normal(scale=5.0, size=clean.shape)
    y = lowpass(noisy, FS, cutoff=6.0)
    assert y.shape == noisy.shape and y.dtype == np.float64
    err_before = np.sqrt(np.mean((noisy - clean) ** 2))
    err_after = np.sqrt(np.mean((y - clean) ** 2))
    assert err_after < 0.4 * err_before
    moved = lowpass(np.moveaxis(noisy, 0, 2), FS, axis=2)
    np.testing.assert_allclose(np.moveaxis(moved, 2, 0), y, atol=1e-12)
    y32 = lowpass(noisy.astype(np.float32), FS)
    assert y32.dtype == np.float32
    np.testing.assert_allclose(y32, y, atol=1e-3)
    ramp = np.linspace(0, 50, 200)  # 0.25 per frame
    np.testing.assert_allclose(lowpass(ramp, FS), ramp, atol=1e-6)  # long odd padding: no start-up transient
    default_pad = signal.sosfiltfilt(signal.butter(4, 6.0, fs=FS, output="sos"), ramp)
    assert np.abs(default_pad - ramp).max() > 0.01  # SciPy's 15-frame padding alone leaves one


def _smooth_rotations(T):
    t = np.arange(T) / FS
    rv = np.stack([0.8 * np.sin(2 * np.pi * 0.7 * t), 1.5 * t, 0.4 * np.cos(2 * np.pi * 1.1 * t)], -1)
    return rotvec_to_matrix(rv)  # turns through more than 180 deg: quaternion signs flip on canonicalization


def _angles(R1, R2):
    return np.degrees(np.linalg.norm(Rotation.from_matrix(np.swapaxes(R1, -1, -2) @ R2).as_rotvec(), axis=-1))


def test_rotation_filtering_reduces_angular_error():
    T = 400
    clean = _smooth_rotations(T)
    noise = rotvec_to_matrix(np.random.default_rng(1).normal(scale=np.radians(2.0), size=(T, 3)))
    noisy = clean @ noise
    out = lowpass_rotations(noisy, FS)
    before, after = _angles(noisy, clean), _angles(out, clean)
    # white noise keeps ~sqrt(2 x 6 Hz x 0.9 / 100 Hz) ~ 1/3 of its amplitude (measured 0.38)
    assert after.mean() < 0.45 * before.mean()
    np.testing.assert_allclose(np.swapaxes(out, -1, -2) @ out, np.broadcast_to(np.eye(3), out.shape), atol=1e-12)
    # a smooth rotation alone passes almost unchanged; at the two ends odd padding bends the
    # curvature (15 rad/s^2 / (2 pi 6 Hz)^2 ~ 0.6 deg): a few tenths of a degree, gone after ~0.4 s
    passed = _angles(lowpass_rotations(clean, FS), clean)
    assert passed[40:-40].max() < 0.002 and passed.max() < 0.3


def test_quaternion_sign_flips_make_no_spikes():
    T = 300
    q = matrix_to_quaternion(_smooth_rotations(T))[:, None, :] * np.ones((1, 2, 1))
    flipped = q * np.random.default_rng(2).choice([-1.0, 1.0], size=(T, 2, 1))
    out = lowpass_quaternions(flipped, FS)
    np.testing.assert_allclose(np.linalg.norm(out, axis=-1), 1.0, atol=1e-12)
    R_clean = quaternion_to_matrix(q)
    step_out = _angles(quaternion_to_matrix(out[1:]), quaternion_to_matrix(out[:-1]))
    step_clean = _angles(R_clean[1:], R_clean[:-1])
    assert step_out.max() < 1.02 * step_clean.max()  # no spikes: frame-to-frame steps as in the input
    assert np.all(np.sum(out[1:] * out[:-1], -1) > 0)  # and sign-continuous
    R_out = quaternion_to_matrix(out)
    assert _angles(R_out[40:-40, 0], quaternion_to_matrix(q[40:-40, 0])).max() < 0.002
    naive = signal.sosfiltfilt(signal.butter(4, 6.0, fs=FS, output="sos"), flipped, axis=0)
    naive_R = quaternion_to_matrix(naive)
    assert _angles(naive_R[:, 0], quaternion_to_matrix(q[:, 0])).max() > 20  # what continuity prevents


def test_rotation_filter_commutes_with_a_fixed_rotation():
    T = 120
    clean = _smooth_rotations(T)
    noisy = clean @ rotvec_to_matrix(np.random.default_rng(5).normal(scale=0.05, size=(T, 3)))
    G = Rotation.from_rotvec([0.3, -2.0, 1.0]).as_matrix()
    # turning the whole motion turns the filtered motion the same way (no preferred frame)
    np.testing.assert_allclose(lowpass_rotations(G @ noisy, FS), G @ lowpass_rotations(noisy, FS), atol=1e-12)
    still = np.broadcast_to(G, (T, 3, 3))
    np.testing.assert_allclose(lowpass_rotations(still, FS), still, atol=1e-12)


def test_short_sequences():
    assert min_frames(4) == 16 and min_frames(2) == 10
    x = np.sin(np.arange(16) / 5.0)
    assert lowpass(x, FS).shape == (16,)
    with pytest.raises(nssjax.InvalidInputError, match="15 frames.*order 4 needs at least 16.*order 2 needs 10"):
        lowpass(x[:15], FS)
    assert lowpass(x[:10], FS, order=2).shape == (10,)
    with pytest.raises(nssjax.InvalidInputError, match="R has 5 frames"):
        lowpass_rotations(np.broadcast_to(np.eye(3), (5, 3, 3)), FS)


def test_bad_cutoff_order_and_nan_frames():
    x = np.zeros((50, 3))
    with pytest.raises(nssjax.InvalidInputError, match=r"cutoff 6 Hz .*Nyquist frequency 5 Hz.*fs = 10 Hz"):
        lowpass(x, 10.0)  # the paper's 10 Hz capture with the default cutoff
    with pytest.raises(nssjax.InvalidInputError, match="cutoff 50 Hz.*Nyquist frequency 50 Hz"):
        lowpass(x, 100.0, cutoff=50.0)
    with pytest.raises(nssjax.InvalidInputError, match="order must be a positive integer"):
        lowpass(x, 100.0, order=0)
    with pytest.raises(nssjax.InvalidInputError, match="order"):
        lowpass(x, 100.0, order=2.5)
    with pytest.raises(nssjax.InvalidInputError, match="fs must be a positive"):
        lowpass(x, -1.0)
    x[[3, 17]] = np.nan
    with pytest.raises(nssjax.InvalidInputError, match=r"2 of 50 frames \(3, 17\)"):
        lowpass(x, 100.0)
    q = np.tile([1.0, 0, 0, 0], (50, 1))
    q[7, 2] = np.inf
    with pytest.raises(nssjax.InvalidInputError, match=r"1 of 50 frames \(7\)"):
        lowpass_quaternions(q, 100.0)
    with pytest.raises(nssjax.InvalidInputError, match=r"shape \(T, \.\.\., 4\)"):
        lowpass_quaternions(np.zeros((50, 3)), 100.0)
