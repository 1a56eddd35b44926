"""The run's output folder: checked before anything is written, held by one run at a time, tidied on start.

- :func:`check_out_dir` refuses an `--out` that is a file (or lies under one), and a symbolic link planted where
  the run writes (the lock, the result files or a folder of theirs inside `--out`), before any route starts.
- :class:`OutDirLock` is an exclusive ``flock`` on ``<out>/.wzbench.lock`` for the whole run; a second run
  into the same folder is refused, naming the pid that holds it. The kernel drops the lock when its process
  ends, SIGKILL included, so a killed run never leaves a stale lock; a run that ends removes the file.
- :func:`remove_stale_temp` deletes the temporary files an atomic write leaves behind when its process is killed
  between write and rename (``.results.json.<random>.tmp``); it runs under the lock, so no writer is live.
"""
from __future__ import annotations

import fcntl
import os
import stat
from pathlib import Path

from wzbench.errors import InputError

LOCK_NAME = ".wzbench.lock"


def check_out_dir(out: str | os.PathLike, names: tuple[str, ...] = ()) -> Path:
    """`out` as a Path if it is, or can become, a folder; InputError otherwise, and for a symbolic link at the
    lock or at any of `names` (paths under `out`, e.g. ``wzbench/summary.json``) or a folder of theirs below
    `out` (`out` itself may be a link). Writes nothing."""
    path = Path(out)
    for p in (path, *path.parents):
        if p.exists():
            if not p.is_dir():
                what = "is a file" if p == path else f"lies under {p}, which is a file"
                raise InputError(str(out), "--out", f"{what}; --out names a folder for the run's results")
            if not os.access(p, os.W_OK | os.X_OK):
                raise InputError(str(out), "--out", f"{p} is not writable")
            break
    for name in (LOCK_NAME, *names):
        parts = Path(name).parts
        for i in range(len(parts)):
            p = path.joinpath(*parts[:i + 1])
            if p.is_symlink():
                raise InputError(str(p), "--out", "is a symbolic link; wzbench writes nothing through a link inside "
                                 "--out (remove it or choose another --out)")
    return path


class OutDirLock:
    """Exclusive lock on an output folder (creates the folder). Use as a context manager or acquire/release."""

    def __init__(self, out: str | os.PathLike):
        self.out = Path(out)
        self.path = self.out / LOCK_NAME
        self._fd: int | None = None

    def acquire(self) -> "OutDirLock":
        self.out.mkdir(parents=True, exist_ok=True)
        while True:
            try:
                fd = os.open(self.path, os.O_RDWR | os.O_CREAT | os.O_NOFOLLOW | os.O_CLOEXEC, 0o644)
            except OSError as exc:  # ELOOP: a symbolic link planted as the lock
                raise InputError(str(self.path), "--out", f"cannot open the run's lock file ({exc.strerror}); "
                                 "remove it or choose another --out") from None
            st = os.fstat(fd)
            if not stat.S_ISREG(st.st_mode) or st.st_nlink > 1:
                os.close(fd)
                raise InputError(str(self.path), "--out", "is not a plain file of this folder (a hard link or "
                                 "special file); remove it or choose another --out")
            try:
                fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
            except BlockingIOError:
                holder = os.read(fd, 64).decode(errors="replace").strip() or "unknown"
                os.close(fd)
                raise InputError(str(self.out), "--out", f"another wzbench run (pid {holder}) is writing this "
                                 "folder; wait for it to end or choose another --out") from None
            try:
                same = os.stat(self.path, follow_symlinks=False).st_ino == st.st_ino
            except FileNotFoundError:
                same = False
            if same:
                break
            os.close(fd)  # the run before removed the file as we opened it: lock the new one
        os.ftruncate(fd, 0)
        os.write(fd, f"{os.getpid()}\n".encode())
        self._fd = fd
        return self

    def release(self) -> None:
        """Remove the lock file (while still holding it), then unlock."""
        if self._fd is not None:
            try:
                try:
                    if os.stat(self.path, follow_symlinks=False).st_ino == os.fstat(self._fd).st_ino:
                        os.unlink(self.path)
                except FileNotFoundError:
                    pass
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
