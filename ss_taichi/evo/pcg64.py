"""A run's NumPy random stream, drawn from inside compiled (Numba) code: the same numbers, in the same order.

Every run owns a ``numpy.random.Generator`` on a PCG64 bit generator (derived from the run's root seed). Compiled
operators must draw from that very stream, or a run's decisions would depend on the engine. Handing the
``Generator`` object to a Numba function costs ~27 µs per call (its unboxing), more than a whole birth, so this
module instead views the bit generator's C state in place — :class:`StreamState` is two small NumPy arrays over
NumPy's own ``pcg64_state`` memory — and re-implements, bit for bit, the few NumPy algorithms the operators use:

* ``next_uint64``: PCG64 (XSL-RR 128/64, NumPy's default bit generator): ``state = state · M + inc`` (mod 2¹²⁸),
  output ``rotr64(hi ^ lo, hi >> 58)`` of the new state;
* ``next_uint32``: NumPy's PCG64 buffering (the high half of a 64-bit draw is kept for the next 32-bit draw);
* ``Generator.random()`` = ``(next_uint64 >> 11) · 2⁻⁵³``; ``uniform(low, high, n)`` = ``low + (high − low) · random``;
* ``Generator.integers(low, high)`` for ranges below 2³²: Lemire's bounded multiply with rejection on 32-bit draws
  (``buffered_bounded_lemire_uint32`` of NumPy's ``distributions.c``).

Draws made here advance the Python ``Generator`` too (it is the same memory), so Python and compiled code can take
turns on one stream. tests/evo/test_pcg64.py checks every function against NumPy, interleaved with NumPy's own
draws. Only the little-endian native 128-bit layout of x86-64 and arm64 builds is supported; :func:`stream_state`
checks the layout against ``bit_generator.state`` and raises ``TypeError`` otherwise (callers then use NumPy).
"""

from __future__ import annotations

import ctypes

import numba
import numpy as np

__all__ = ["StreamState", "stream_state", "next_uint64", "next_uint32", "next_double", "random_array", "uniform_array",
           "integers"]

_jit = numba.njit(cache=True, nogil=True)

_MULT_HI = np.uint64(2549297995355413924)  # PCG_DEFAULT_MULTIPLIER_128, high and low words
_MULT_LO = np.uint64(4865540595714422341)
_M32 = np.uint64(0xFFFFFFFF)
_S32, _S11, _S58, _S63 = np.uint64(32), np.uint64(11), np.uint64(58), np.uint64(63)
_ONE = np.uint64(1)
_TO_DOUBLE = 1.0 / 9007199254740992.0  # 2**-53


class StreamState:
    """Views of one PCG64 bit generator's C state (kept alive with the generator they view).

    Attributes:
        words: ``(4,)`` uint64 ``[state_lo, state_hi, inc_lo, inc_hi]`` (NumPy's ``pcg64_random_t``).
        buffer: ``(2,)`` uint32 ``[has_uint32, uinteger]`` (the 32-bit draw buffer of ``pcg64_state``).
    """

    __slots__ = ("generator", "words", "buffer")

    def __init__(self, generator: np.random.Generator) -> None:
        bit_generator = generator.bit_generator
        if type(bit_generator) is not np.random.PCG64:
            raise TypeError(f"compiled draws need a PCG64 bit generator, got {type(bit_generator).__name__}")
        address = bit_generator.ctypes.state_address
        pcg_state = ctypes.c_void_p.from_address(address).value  # pcg64_state.pcg_state
        self.generator = generator
        self.words = np.ctypeslib.as_array((ctypes.c_uint64 * 4).from_address(pcg_state))
        self.buffer = np.ctypeslib.as_array((ctypes.c_uint32 * 2).from_address(address + 8))
        state = bit_generator.state
        lo, hi, inc_lo, inc_hi = (int(w) for w in self.words)
        if (hi << 64 | lo, inc_hi << 64 | inc_lo, int(self.buffer[0]), int(self.buffer[1])) != (
                state["state"]["state"], state["state"]["inc"], state["has_uint32"], state["uinteger"]):
            raise TypeError("this NumPy build lays out the PCG64 state differently; compiled draws are unavailable")


_STATES: dict[int, StreamState] = {}
_MAX_STATES = 8192


def stream_state(generator: np.random.Generator) -> StreamState:
    """The :class:`StreamState` of ``generator`` (cached by identity; the cache holds the generator, so an id is
    never reused while cached, and is emptied when it reaches a few thousand entries)."""
    state = _STATES.get(id(generator))
    if state is None or state.generator is not generator:
        if len(_STATES) >= _MAX_STATES:
            _STATES.clear()
        state = _STATES[id(generator)] = StreamState(generator)
    return state


@_jit
def _mul_hi(a, b):
    """High 64 bits of the 128-bit product of two uint64."""
    a_lo, a_hi = a & _M32, a >> _S32
    b_lo, b_hi = b & _M32, b >> _S32
    t = a_lo * b_lo
    k = t >> _S32
    t = a_hi * b_lo + k
    w1, w2 = t & _M32, t >> _S32
    t = a_lo * b_hi + w1
    return a_hi * b_hi + w2 + (t >> _S32)


@_jit
def next_uint64(words):
    """One PCG64 step (``pcg64_random_r``) on ``words``; returns the 64-bit output."""
    lo, hi = words[0], words[1]
    new_lo = lo * _MULT_LO
    new_hi = _mul_hi(lo, _MULT_LO) + hi * _MULT_LO + lo * _MULT_HI
    sum_lo = new_lo + words[2]
    new_hi = new_hi + words[3] + (_ONE if sum_lo < new_lo else np.uint64(0))
    words[0], words[1] = sum_lo, new_hi
    x = new_hi ^ sum_lo
    rot = new_hi >> _S58
    return (x >> rot) | (x << ((-rot) & _S63))


@_jit
def next_uint32(words, buffer):
    """NumPy's ``pcg64_next32``: the buffered high half of the previous 64-bit draw, else a new draw's low half."""
    if buffer[0]:
        buffer[0] = 0
        return np.uint64(buffer[1])
    value = next_uint64(words)
    buffer[0] = 1
    buffer[1] = np.uint32(value >> _S32)
    return value & _M32


@_jit
def next_double(words):
    """``Generator.random()``: a double in [0, 1) from the top 53 bits of one 64-bit draw."""
    return np.float64(next_uint64(words) >> _S11) * _TO_DOUBLE


@_jit
def random_array(words, n):
    """``Generator.random(n)``: ``(n,)`` float64."""
    out = np.empty(n)
    for i in range(n):
        out[i] = next_double(words)
    return out


@_jit
def uniform_array(words, low, high, n):
    """``Generator.uniform(low, high, n)``: ``(n,)`` float64 ``low + (high - low) · random``."""
    span = high - low
    out = np.empty(n)
    for i in range(n):
        out[i] = low + span * next_double(words)
    return out


@_jit
def integers(words, buffer, low, high):
    """``Generator.integers(low, high)`` (int64, ``high`` exclusive, ``0 < high - low < 2**32``); ``low`` if the
    range is one value. Lemire's bounded multiply on 32-bit draws, with NumPy's rejection threshold."""
    rng = np.uint64(high - low - 1)  # inclusive span
    if rng == 0:
        return low
    rng_excl = rng + _ONE
    m = next_uint32(words, buffer) * rng_excl
    leftover = m & _M32
    if leftover < rng_excl:
        threshold = (_M32 - rng) % rng_excl
        while leftover < threshold:
            m = next_uint32(words, buffer) * rng_excl
            leftover = m & _M32
    return low + np.int64(m >> _S32)
