"""The per-user cache folder and per-file-version memos, shared by the runner and the agents.

`cache_dir()` is `$WZBENCH_CACHE` (default `~/.cache/wzbench`): built shims (`native/`) and exported models
(`onnx/`) live there. `per_file_version` remembers a function of a file per process, keyed by the file's resolved
path, size and mtime, so a file read before the run and again for each route's agent is read once.
"""
from __future__ import annotations

import functools
import hashlib
import os
from pathlib import Path
from typing import Callable, TypeVar

T = TypeVar("T")


def cache_dir(sub: str | None = None) -> Path:
    """`$WZBENCH_CACHE` (default `~/.cache/wzbench`), or its folder `sub`; not created here."""
    root = Path(os.environ.get("WZBENCH_CACHE") or Path.home() / ".cache" / "wzbench")
    return root / sub if sub else root


def per_file_version(fn: Callable[[Path], T]) -> Callable[[str | Path], T]:
    """`fn(path)` computed once per process for each (resolved path, size, mtime) of the file."""
    memo: dict[tuple[str, int, int], T] = {}

    @functools.wraps(fn)
    def wrapper(path: str | Path) -> T:
        st = os.stat(path)
        key = (str(Path(path).resolve()), st.st_size, st.st_mtime_ns)
        if key not in memo:
            memo[key] = fn(Path(path))
        return memo[key]

    return wrapper


@per_file_version
def file_sha256(path: Path) -> str:
    """sha256 of a file's bytes."""
    h = hashlib.sha256()
    with open(path, "rb") as fh:
        for block in iter(lambda: fh.read(1 << 20), b""):
            h.update(block)
    return h.hexdigest()
