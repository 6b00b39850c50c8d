"""Writing files safely: atomic replacement, usual permissions, symlinks kept.

Every file fuzzyhinf writes (designs, results, reports, figures, compiled
libraries) goes through :func:`atomic_write_bytes`:

- the data go to a temporary file in the target's folder, are flushed to
  disk and renamed over the target, so a reader sees the old file or the
  whole new one, never a part, and nothing is left behind when writing fails;
- a new file gets the mode ``open()`` would give it: the temporary file is
  created with ``os.open(..., 0o666)`` and the kernel applies the umask (the
  process-wide umask is never read by setting it, so other threads are not
  disturbed); an existing file keeps its mode;
- when the target is a symbolic link, the file it points to is replaced and
  the link keeps pointing where it did.
"""
from __future__ import annotations

import os
import stat
from pathlib import Path

__all__ = ["atomic_write_bytes", "atomic_write_text", "resolve_output"]


def resolve_output(path: str | os.PathLike) -> Path:
    """The file a write to ``path`` replaces: ``path`` itself, or the target of its symlinks.

    A chain of links is followed to its end (the end need not exist yet).
    """
    p = Path(path)
    if p.is_symlink():
        return Path(os.path.realpath(p))
    return p


def _temporary(folder: Path, name: str) -> tuple[int, Path]:
    """Create ``folder/.name.<random>.tmp`` exclusively with mode 0o666 minus the umask."""
    for _ in range(100):
        tmp = folder / f".{name}.{os.urandom(6).hex()}.tmp"
        try:
            return os.open(tmp, os.O_WRONLY | os.O_CREAT | os.O_EXCL | getattr(os, "O_CLOEXEC", 0), 0o666), tmp
        except FileExistsError:
            continue
    raise FileExistsError(f"could not create a temporary file in {folder}")


def atomic_write_bytes(path: str | os.PathLike, data: bytes, mode: int | None = None) -> Path:
    """Write ``data`` to ``path`` atomically (temporary file, fsync, rename).

    Parameters
    ----------
    path : str or path-like
        The output file; its folder is created when missing. A symbolic link
        is followed: its target is replaced, the link stays.
    data : bytes
    mode : int, optional
        Permission bits to set (default: an existing file's own, else 0o666
        minus the umask, as ``open()`` gives).

    Returns
    -------
    Path
        ``path`` as given.
    """
    p = Path(path)
    target = resolve_output(p)
    target.parent.mkdir(parents=True, exist_ok=True)
    if mode is None:
        try:
            mode = stat.S_IMODE(target.stat().st_mode)
        except FileNotFoundError:
            mode = None  # keep what the kernel gave the new file (umask applied)
    fd, tmp = _temporary(target.parent, target.name)
    try:
        with os.fdopen(fd, "wb") as fh:
            fh.write(data)
            fh.flush()
            if mode is not None:
                os.fchmod(fh.fileno(), mode)
            os.fsync(fh.fileno())
        os.replace(tmp, target)
    except BaseException:
        try:
            os.unlink(tmp)
        except FileNotFoundError:
            pass
        raise
    return p


def atomic_write_text(path: str | os.PathLike, text: str) -> Path:
    """Write ``text`` (UTF-8) to ``path`` atomically, as :func:`atomic_write_bytes`."""
    return atomic_write_bytes(path, text.encode("utf-8"))
