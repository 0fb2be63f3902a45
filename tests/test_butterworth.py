"""nssjax.sequence.butterworth against SciPy's butter / sosfiltfilt, the reference it replaces."""

from __future__ import annotations

import subprocess
import sys

import numpy as np
from hypothesis import given, settings
from hypothesis import strategies as st
from scipy import signal

from nssjax.sequence.butterworth import butter_lowpass_sos, sos_padlen, sosfiltfilt


@settings(max_examples=60, deadline=None)
@given(
    order=st.integers(1, 10),
    fs=st.floats(5.0, 500.0),
    share=st.floats(0.01, 0.95),
)
def test_design_has_scipys_response_and_sections(order, fs, share):
    cutoff = share * fs / 2
    ours = butter_lowpass_sos(order, cutoff, fs)
    ref = signal.butter(order, cutoff, fs=fs, output="sos")
    assert ours.shape == ref.shape
    assert sos_padlen(ours) == sos_padlen(ref)
    w = np.linspace(0.0, np.pi, 200)
    _, h_ours = signal.sosfreqz(ours, worN=w)
    _, h_ref = signal.sosfreqz(ref, worN=w)
    np.testing.assert_allclose(np.abs(h_ours), np.abs(h_ref), atol=1e-9)
    np.testing.assert_allclose(h_ours, h_ref, atol=1e-7)
    np.testing.assert_allclose(abs(signal.sosfreqz(ours, worN=[2 * np.pi * cutoff / fs])[1][0]), 2**-0.5, rtol=1e-9)


@settings(max_examples=60, deadline=None)
@given(
    order=st.integers(1, 8),
    share=st.floats(0.05, 0.9),
    T=st.integers(30, 120),
    extra=st.integers(0, 40),
    seed=st.integers(0, 2**31 - 1),
)
def test_zero_phase_filtering_matches_sosfiltfilt(order, share, T, extra, seed):
    fs = 60.0
    sos = butter_lowpass_sos(order, share * fs / 2, fs)
    padlen = min(T - 1, sos_padlen(sos) + extra)
    x = np.random.default_rng(seed).normal(size=(T, 3, 2)) * 100 + np.linspace(0, 50, T)[:, None, None]
    ref = signal.sosfiltfilt(sos, x, axis=0, padlen=padlen)
    np.testing.assert_allclose(sosfiltfilt(sos, x, padlen), ref, atol=1e-9 * np.abs(x).max())


def test_one_dimensional_input_a_constant_and_no_padding():
    sos = butter_lowpass_sos(4, 6.0, 100.0)
    x = 3.0 + 2.0 * np.arange(80.0) + np.sin(np.arange(80.0))
    for padlen in (0, 1, 30, 79):
        np.testing.assert_allclose(sosfiltfilt(sos, x, padlen), signal.sosfiltfilt(sos, x, padlen=padlen), atol=1e-9)
    np.testing.assert_allclose(sosfiltfilt(sos, np.full(50, 7.0), 20), 7.0, atol=1e-12)  # the steady start state


def test_filtering_a_motion_does_not_import_scipy_signal():
    code = (
        "import sys, numpy as np; from nssjax.sequence import lowpass, lowpass_rotations\n"
        "lowpass(np.random.default_rng(0).normal(size=(40, 3)), 100.0)\n"
        "lowpass_rotations(np.tile(np.eye(3), (40, 1, 1)), 100.0)\n"
        "print('scipy.signal' in sys.modules)"
    )
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert out.stdout.strip() == "False"
