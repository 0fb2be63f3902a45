"""nssjax.buckets: every scheme covers its size, stays on its grid and pads little."""

from __future__ import annotations

from hypothesis import given
from hypothesis import strategies as st

from nssjax.buckets import octave_bucket, power_of_two, round_up, width_bucket


@given(st.integers(0, 10**6), st.integers(1, 512))
def test_round_up_is_the_next_multiple(n, step):
    b = round_up(n, step)
    assert b % step == 0 and n <= b < n + step


@given(st.integers(0, 10**6))
def test_power_of_two_is_the_next_power(n):
    b = power_of_two(n)
    assert b & (b - 1) == 0 and b >= max(n, 1) and (b == 1 or b < 2 * n)


@given(st.integers(1, 10**6))
def test_octave_buckets_pad_at_most_a_ninth_and_are_few(n):
    b = octave_bucket(n)
    assert b % 64 == 0 and b >= n
    assert b <= max(64, 1.0905 * n + 64)  # 2 ** (1/8) = 1.0905, plus rounding to the multiple
    assert octave_bucket(b) == b  # a bucket is its own bucket


def test_octave_buckets_grow_logarithmically():
    sizes = {octave_bucket(n) for n in range(1, 30_001)}
    assert len(sizes) <= 8 * 9 + 1  # 1/8 octave from 64 to 32768: about 72 shapes for 30,000 sizes


@given(st.integers(1, 400))
def test_width_buckets_are_the_grid_connectivities_then_multiples_of_8(k):
    b = width_bucket(k)
    assert b >= k and (b in (6, 18, 26) or (b % 8 == 0 and b > 26 and b - k < 8))
