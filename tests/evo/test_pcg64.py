"""Compiled draws (ss_taichi.evo.pcg64) against NumPy's Generator, interleaved with NumPy's own draws."""

from __future__ import annotations

import numpy as np
import pytest

from ss_taichi.evo import pcg64


def test_each_draw_matches_numpy_and_advances_the_generator():
    ours, theirs = np.random.default_rng(11), np.random.default_rng(11)
    st = pcg64.stream_state(ours)
    spans = [1, 2, 3, 7, 11, 13, 250, 251, 1000, 65_537, 2**31 + 5, 2**32 - 1]
    for t in range(3000):
        kind = t % 6
        if kind == 0:
            assert pcg64.next_double(st.words) == theirs.random()
        elif kind == 1:
            span = spans[t % len(spans)]
            low = (t * 7919) % 50 - 25
            assert pcg64.integers(st.words, st.buffer, low, low + span) == theirs.integers(low, low + span)
        elif kind == 2:
            n = t % 17
            np.testing.assert_array_equal(pcg64.random_array(st.words, n), theirs.random(n))
        elif kind == 3:
            n = t % 13
            np.testing.assert_array_equal(pcg64.uniform_array(st.words, -0.8, 0.8, n), theirs.uniform(-0.8, 0.8, n))
        elif kind == 4:  # NumPy draws on the shared state between compiled ones: both streams stay aligned
            assert ours.integers(0, 9 + t % 5) == theirs.integers(0, 9 + t % 5)
        else:
            assert pcg64.next_uint64(st.words) == theirs.bit_generator.random_raw()
    assert ours.random() == theirs.random()
    assert ours.bit_generator.state == theirs.bit_generator.state


def test_buffered_half_is_shared_with_numpy():
    # a 32-bit draw leaves the high half buffered; the next 32-bit draw takes it, on either side
    ours, theirs = np.random.default_rng(3), np.random.default_rng(3)
    st = pcg64.stream_state(ours)
    assert pcg64.integers(st.words, st.buffer, 0, 10) == theirs.integers(0, 10)
    assert ours.bit_generator.state["has_uint32"] == 1
    assert ours.integers(0, 1000) == theirs.integers(0, 1000)
    assert pcg64.next_uint32(st.words, st.buffer) == theirs.bit_generator.random_raw() & 0xFFFFFFFF
    theirs.bit_generator.state = {**theirs.bit_generator.state, "has_uint32": 1,
                                  "uinteger": ours.bit_generator.state["uinteger"]}
    assert ours.bit_generator.state == theirs.bit_generator.state


def test_state_is_cached_by_identity_and_other_bit_generators_are_refused():
    rng = np.random.default_rng(0)
    assert pcg64.stream_state(rng) is pcg64.stream_state(rng)
    assert pcg64.stream_state(np.random.default_rng(0)) is not pcg64.stream_state(rng)
    with pytest.raises(TypeError, match="PCG64"):
        pcg64.stream_state(np.random.Generator(np.random.MT19937(0)))
