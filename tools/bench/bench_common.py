"""What the benchmarks share: the seed lists they take on the command line."""

from __future__ import annotations


def parse_seeds(text: str) -> list[int]:
    """``1-6`` or ``1,4,9`` or ``1-3,7``: the seeds, in order. Raises ValueError naming the bad part."""
    seeds: list[int] = []
    for part in text.split(","):
        first, _, last = part.strip().partition("-")
        try:
            seeds.extend(range(int(first), int(last or first) + 1))
        except ValueError:
            raise ValueError(f"--seeds: {part!r} is not a seed or a range like 1-6") from None
    return seeds
