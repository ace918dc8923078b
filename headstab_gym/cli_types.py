"""Argument types of the ``headstab`` command: each rejects a bad value in argparse, with the
option's name and exit code 2, before any work is done."""

from __future__ import annotations

import argparse
import math
import os
from pathlib import Path

#: Largest texture (rad) any command accepts (the core's bound: MAX_TERRAIN_SIGMA).
MAX_SIGMA = 0.5
#: Largest number of walking steps ``simulate`` keeps in memory.
MAX_SIMULATE_STEPS = 1_000_000


def positive_int(text: str) -> int:
    try:
        v = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected an integer, got {text!r}") from None
    if v < 1:
        raise argparse.ArgumentTypeError(f"must be >= 1, got {v}")
    return v


def nonneg_int(text: str) -> int:
    try:
        v = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected an integer, got {text!r}") from None
    if not (0 <= v < 2**64):
        raise argparse.ArgumentTypeError(f"must lie in [0, 2**64), got {v}")
    return v


def positive_float(text: str) -> float:
    try:
        v = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected a number, got {text!r}") from None
    if not (math.isfinite(v) and v > 0):
        raise argparse.ArgumentTypeError(f"must be finite and > 0, got {text}")
    return v


def sigma(text: str) -> float:
    """A terrain texture in [0, MAX_SIGMA] rad."""
    try:
        v = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected a number, got {text!r}") from None
    if not (math.isfinite(v) and 0 <= v <= MAX_SIGMA):
        raise argparse.ArgumentTypeError(f"must lie in [0, {MAX_SIGMA}] rad, got {text}")
    return v


def positive_sigma(text: str) -> float:
    v = sigma(text)
    if v <= 0:
        raise argparse.ArgumentTypeError("must be > 0 (rough terrain)")
    return v


def out_file(text: str) -> str:
    """A file to write: its directory must exist and be writable, and it must not be one."""
    p = Path(text)
    parent = p.parent if str(p.parent) else Path(".")
    if p.is_dir():
        raise argparse.ArgumentTypeError(f"{text!r} is a directory, expected a file name")
    if not parent.is_dir():
        raise argparse.ArgumentTypeError(f"directory {str(parent)!r} does not exist")
    if not os.access(parent, os.W_OK):
        raise argparse.ArgumentTypeError(f"directory {str(parent)!r} is not writable")
    return text


def out_dir(text: str) -> str:
    """A directory to write into, created with its parents when missing (``mkdir -p``): refused
    when it, or its nearest existing ancestor, is not a directory."""
    p = Path(text)
    if p.exists() and not p.is_dir():
        raise argparse.ArgumentTypeError(f"{text!r} exists and is not a directory")
    anc = p
    while not anc.exists() and anc != anc.parent:
        anc = anc.parent
    if anc.exists() and not anc.is_dir():
        raise argparse.ArgumentTypeError(f"{str(anc)!r} is a file, so {text!r} cannot be created")
    return text


def in_file(text: str) -> str:
    """An existing, readable file."""
    p = Path(text)
    if p.is_dir():
        raise argparse.ArgumentTypeError(f"{text!r} is a directory, expected a file")
    if not p.is_file():
        raise argparse.ArgumentTypeError(f"no such file: {text!r}")
    return text
