"""SplitMix64 (docs/sampling.md) and FNV-1a 64, scalar and vectorised (numpy).

SplitMix64 is counter based: the k-th output (k = 1, 2, ...) of a stream whose state starts at s is
mix(s + k * GAMMA) (wrapping), so a block of outputs can be computed with numpy uint64 arithmetic.
"""
import numpy as np

MASK = (1 << 64) - 1
GAMMA = 0x9E3779B97F4A7C15
M1 = 0xBF58476D1CE4E5B9
M2 = 0x94D049BB133111EB
FNV_OFFSET = 0xCBF29CE484222325
FNV_PRIME = 0x100000001B3
DEFAULT_SAMPLING_SEED = 0x5EED_7A4E_7000_0001


def fnv1a64(data: bytes) -> int:
    h = FNV_OFFSET
    for b in data:
        h ^= b
        h = (h * FNV_PRIME) & MASK
    return h


def _mix(z):
    z = z.copy()
    z ^= z >> np.uint64(30)
    z *= np.uint64(M1)
    z ^= z >> np.uint64(27)
    z *= np.uint64(M2)
    z ^= z >> np.uint64(31)
    return z


class SplitMix64:
    """Stream with explicit state; draws in blocks are identical to repeated next_u64()."""

    def __init__(self, state: int):
        self.state = state & MASK

    def next_u64_block(self, n: int) -> np.ndarray:
        with np.errstate(over="ignore"):
            k = np.arange(1, n + 1, dtype=np.uint64)
            s = np.uint64(self.state) + k * np.uint64(GAMMA)
            out = _mix(s)
        self.state = (self.state + n * GAMMA) & MASK
        return out

    def next_f64_block(self, n: int) -> np.ndarray:
        """(next_u64() >> 11) * 2^-53, exact in f64, in [0, 1)."""
        z = self.next_u64_block(n) >> np.uint64(11)
        return z.astype(np.float64) * (2.0 ** -53)

    def next_u64(self) -> int:
        return int(self.next_u64_block(1)[0])

    def next_f64(self) -> float:
        return float(self.next_f64_block(1)[0])


def stage_state(seed: int, stage: int) -> int:
    """docs/sampling.md: state = seed ^ (0x9E3779B97F4A7C15 * stage) (wrapping)."""
    return (seed ^ ((GAMMA * stage) & MASK)) & MASK


def _selftest():
    # scalar reference implementation, straight from docs/sampling.md
    st = 1234567
    ref = []
    for _ in range(5):
        st = (st + GAMMA) & MASK
        z = st
        z = ((z ^ (z >> 30)) * M1) & MASK
        z = ((z ^ (z >> 27)) * M2) & MASK
        ref.append(z ^ (z >> 31))
    r = SplitMix64(1234567)
    got = [int(x) for x in r.next_u64_block(3)] + [r.next_u64(), r.next_u64()]
    assert got == ref, (got, ref)
    # well-known SplitMix64 value: seed 0 -> first output 0xE220A8397B1DCDAF
    assert SplitMix64(0).next_u64() == 0xE220A8397B1DCDAF
    assert fnv1a64(b"") == FNV_OFFSET
    assert fnv1a64(b"a") == 0xAF63DC4C8601EC8C


_selftest()
