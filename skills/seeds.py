"""Seed streams: every random draw of a run is derived from the run's one seed through
:func:`seed_stream`, named for what it draws, so that no two streams coincide (sums such
as ``seed * 31 + member * 7 + k`` can) and a seed reproduces the run."""

from __future__ import annotations

import zlib

import numpy as np


def seed_stream(seed: int, stream: str, *keys: int) -> np.random.SeedSequence:
    """The draws named ``stream`` for ``keys`` (non-negative: a member's index, an attempt)
    under ``seed``; another name or other keys give independent draws."""
    return np.random.SeedSequence([seed, zlib.crc32(stream.encode()), *keys])


def derived_seed(seed: int, stream: str, *keys: int) -> int:
    """:func:`seed_stream` as one integer below 2**31, for the APIs that take an int."""
    return int(seed_stream(seed, stream, *keys).generate_state(1)[0] % 2**31)
