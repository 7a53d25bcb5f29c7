"""NumPy's ``default_rng(entropy).random()`` (SeedSequence → PCG64 → float64) in plain Python.

The allocation draws were defined, and stored allocations made, with NumPy's generator;
this computes the same first double bit for bit without importing NumPy, which would
otherwise be most of what `hcsf assign` waits for at start. The algorithms are NumPy's
(``numpy/random/bit_generator.pyx``: SeedSequence's hash mixing; ``pcg64.h``: PCG XSL-RR
128/64); tests/study/test_pcg64.py checks them against NumPy itself.
"""

from __future__ import annotations

from collections.abc import Sequence

M32 = 0xFFFFFFFF
M64 = 0xFFFFFFFFFFFFFFFF
M128 = (1 << 128) - 1
POOL_SIZE = 4
INIT_A, MULT_A = 0x43B0D7E5, 0x931E8875
INIT_B, MULT_B = 0x8B51F9DD, 0x58F38DED
MIX_MULT_L, MIX_MULT_R = 0xCA01F9DD, 0x4973F715
PCG_MULTIPLIER = (2549297995355413924 << 64) + 4865540595714422341


def _words(entropy: Sequence[int]) -> list[int]:
    """Each non-negative integer as little-endian 32-bit words (0 as one word), concatenated."""
    words: list[int] = []
    for n in entropy:
        if n < 0:
            raise ValueError("expected non-negative integer")
        words.append(n & M32)
        n >>= 32
        while n:
            words.append(n & M32)
            n >>= 32
    return words


def _pool(entropy: Sequence[int]) -> list[int]:
    """SeedSequence's entropy pool of four 32-bit words."""
    words = _words(entropy)
    const = INIT_A

    def hashmix(value: int) -> int:
        nonlocal const
        value ^= const
        const = (const * MULT_A) & M32
        value = (value * const) & M32
        return value ^ (value >> 16)

    def mix(x: int, y: int) -> int:
        result = (MIX_MULT_L * x - MIX_MULT_R * y) & M32
        return result ^ (result >> 16)

    pool = [hashmix(words[i] if i < len(words) else 0) for i in range(POOL_SIZE)]
    for src in range(POOL_SIZE):
        for dst in range(POOL_SIZE):
            if src != dst:
                pool[dst] = mix(pool[dst], hashmix(pool[src]))
    for src in range(POOL_SIZE, len(words)):
        for dst in range(POOL_SIZE):
            pool[dst] = mix(pool[dst], hashmix(words[src]))
    return pool


def _state_words(pool: list[int], n_words: int) -> list[int]:
    """SeedSequence.generate_state(n_words, uint32)."""
    const, out = INIT_B, []
    for i in range(n_words):
        value = pool[i % POOL_SIZE] ^ const
        const = (const * MULT_B) & M32
        value = (value * const) & M32
        out.append(value ^ (value >> 16))
    return out


def first_random(entropy: Sequence[int]) -> float:
    """``numpy.random.default_rng(list(entropy)).random()``: the first double in [0, 1)."""
    w = _state_words(_pool(entropy), 8)
    u64 = [w[2 * i] | (w[2 * i + 1] << 32) for i in range(4)]  # little-endian pairs
    seed, seq = (u64[0] << 64) | u64[1], (u64[2] << 64) | u64[3]
    inc = ((seq << 1) | 1) & M128
    state = (0 * PCG_MULTIPLIER + inc) & M128  # pcg64_srandom_r: step from 0, add seed, step
    state = ((state + seed) * PCG_MULTIPLIER + inc) & M128
    state = (state * PCG_MULTIPLIER + inc) & M128  # the first output's step
    rot = state >> 122
    xored = ((state >> 64) ^ state) & M64
    out = ((xored >> rot) | (xored << (64 - rot))) & M64
    return (out >> 11) * (1.0 / 9007199254740992.0)
