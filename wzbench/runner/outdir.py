"""The run's output folder: checked before anything is written, held by one run at a time, tidied on start.

- :func:`check_out_dir` refuses an `--out` that is a file (or lies under one) before any route starts.
- :class:`OutDirLock` is an exclusive ``flock`` on ``<out>/.wzbench.lock`` for the whole run; a second run
  into the same folder is refused, naming the pid that holds it. The kernel drops the lock when its process
  ends, SIGKILL included, so a killed run never leaves a stale lock.
- :func:`remove_stale_temp` deletes the temporary files an atomic write leaves behind when its process is killed
  between write and rename (``.results.json.<random>.tmp``); it runs under the lock, so no writer is live.
"""
from __future__ import annotations

import fcntl
import os
from pathlib import Path

from wzbench.errors import InputError

LOCK_NAME = ".wzbench.lock"


def check_out_dir(out: str | os.PathLike) -> Path:
    """`out` as a Path if it is, or can become, a folder; InputError otherwise. Writes nothing."""
    path = Path(out)
    for p in (path, *path.parents):
        if p.exists():
            if not p.is_dir():
                what = "is a file" if p == path else f"lies under {p}, which is a file"
                raise InputError(str(out), "--out", f"{what}; --out names a folder for the run's results")
            if not os.access(p, os.W_OK | os.X_OK):
                raise InputError(str(out), "--out", f"{p} is not writable")
            break
    return path


class OutDirLock:
    """Exclusive lock on an output folder (creates the folder). Use as a context manager or acquire/release."""

    def __init__(self, out: str | os.PathLike):
        self.out = Path(out)
        self.path = self.out / LOCK_NAME
        self._fd: int | None = None

    def acquire(self) -> "OutDirLock":
        self.out.mkdir(parents=True, exist_ok=True)
        fd = os.open(self.path, os.O_RDWR | os.O_CREAT, 0o644)
        try:
            fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except BlockingIOError:
            holder = os.read(fd, 64).decode(errors="replace").strip() or "unknown"
            os.close(fd)
            raise InputError(str(self.out), "--out", f"another wzbench run (pid {holder}) is writing this folder; "
                                                     "wait for it to end or choose another --out") from None
        os.ftruncate(fd, 0)
        os.write(fd, f"{os.getpid()}\n".encode())
        self._fd = fd
        return self

    def release(self) -> None:
        if self._fd is not None:
            try:
                os.ftruncate(self._fd, 0)
                fcntl.flock(self._fd, fcntl.LOCK_UN)
            finally:
                os.close(self._fd)
                self._fd = None

    def __enter__(self) -> "OutDirLock":
        return self.acquire()

    def __exit__(self, *exc) -> None:
        self.release()


def remove_stale_temp(out: str | os.PathLike, names: tuple[str, ...]) -> list[Path]:
    """Delete ``.<name>.*.tmp`` files of the given result file names (paths under `out`, e.g.
    ``wzbench/summary.json``) next to them; returns what was removed."""
    removed = []
    for name in names:
        target = Path(out) / name
        for p in target.parent.glob(f".{target.name}.*.tmp"):
            try:
                p.unlink()
                removed.append(p)
            except FileNotFoundError:
                pass
    return removed
