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

Before a command does any work, :func:`check_output_file` and
:class:`OutputFolder` apply the output policy of the command line (see
``docs/user-guide.md``, "Output files"): an output must be writable and of
the right kind (a file or a folder), never one of the command's input
files, and an existing file is replaced only with ``--force`` or when
fuzzyhinf wrote it.  A folder output records the files fuzzyhinf wrote in it,
with their SHA-256, in :data:`MANIFEST`; a file listed there and unchanged
since is "one fuzzyhinf wrote".  A command that writes many files over a
long time (the parts of ``montecarlo`` and ``robustness``) records each one
as it goes, in the append-only :data:`JOURNAL` (:meth:`OutputFolder.write_bytes`),
so that a folder left by a killed command (SIGKILL, SIGTERM, a lost machine)
is still one fuzzyhinf wrote and ``--resume`` can finish it.
"""
from __future__ import annotations

import fnmatch
import hashlib
import json
import os
import stat
from collections.abc import Callable, Iterable
from pathlib import Path

__all__ = ["atomic_write_bytes", "atomic_write_text", "resolve_output", "file_sha256", "OutputError", "check_output_file",
           "OutputFolder", "MANIFEST", "JOURNAL"]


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


MANIFEST = ".fuzzyhinf-outputs.json"
"""Name of the record, in an output folder, of the files fuzzyhinf wrote there (name -> SHA-256)."""

JOURNAL = ".fuzzyhinf-outputs.journal"
"""Name of the append-only record of the files a running command has written so far (one line per
file, ``SHA-256 name``), folded into :data:`MANIFEST` when the command ends."""


class OutputError(ValueError):
    """An output path that cannot, or must not, be written.

    Attributes
    ----------
    option : str
        The command-line option that gave the path (``"--out"``).
    value : str
        The path as given.
    expected : str
        What the option should name.
    """

    def __init__(self, option: str, value, expected: str):
        self.option, self.value, self.expected = option, value, expected
        super().__init__(f"option '{option}': got {str(value)!r}; expected {expected}")


def _same_file(a: Path, b: Path) -> bool:
    try:
        return os.path.samefile(a, b)
    except OSError:
        return os.path.realpath(a) == os.path.realpath(b)


def _probe_writable(folder: Path, option: str, value) -> None:
    """Refuse unless a file can be created in ``folder``, or in the nearest existing folder above it."""
    existing = folder
    while not os.path.lexists(existing) and existing != existing.parent:
        existing = existing.parent
    if not existing.is_dir():
        raise OutputError(option, value, f"a path inside a folder ({existing} is a file, not a folder)")
    try:
        fd, tmp = _temporary(existing, "fuzzyhinf-probe")
    except OSError as exc:
        raise OutputError(option, value, f"a writable place (cannot create a file in {existing}: "
                                         f"{exc.strerror or exc})") from None
    os.close(fd)
    os.unlink(tmp)


def _input_file(given) -> Path:
    """The file an input argument stands for: the path itself, or the shipped example it names
    (:func:`fuzzyhinf.examples.resolve_design`: ``check-spr trolley`` reads the package's file)."""
    from .errors import DesignError
    from .examples import resolve_design

    try:
        return resolve_design(given)
    except DesignError:  # neither a path nor a shipped name: nothing to protect
        return Path(given)


def _refuse_input(target: Path, inputs: Iterable, option: str, value) -> None:
    for given in inputs:
        if given is not None and _input_file(given).exists() and _same_file(target, _input_file(given)):
            raise OutputError(option, value, f"a file other than the input file {given} "
                                             f"(fuzzyhinf never overwrites a file it was given)")


def check_output_file(path, option: str, *, inputs: Iterable = (), force: bool = False,
                      written_by_fuzzyhinf: Callable[[Path], bool] | None = None) -> Path:
    """Check an output file before any work: writable, not a folder, not an input, not someone else's.

    Parameters
    ----------
    path : path-like
        The file to write (a symbolic link is followed: its target is checked
        and will be replaced, the link stays).
    option : str
        The option that gave ``path``, for the message.
    inputs : iterable of path-like
        The command's input files; ``path`` must not be any of them (compared
        as files: through symbolic and hard links).
    force : bool
        Allow replacing an existing file that fuzzyhinf did not write.
    written_by_fuzzyhinf : callable, optional
        ``written_by_fuzzyhinf(file) -> bool`` recognises a file the tool
        wrote, which is replaced without ``force`` (default: none is).

    Returns
    -------
    Path
        ``path``.

    Raises
    ------
    OutputError
        Naming ``option``, the value and what was expected.
    """
    value = os.fspath(path)
    if not value or value.endswith(("/", os.sep)):
        raise OutputError(option, value, "a file name (not a folder)")
    target = resolve_output(value)
    if target.exists():
        if target.is_dir():
            raise OutputError(option, value, f"a file, not the existing folder {target}")
        if not target.is_file():
            raise OutputError(option, value, f"a regular file ({target} is a device, pipe or socket)")
        _refuse_input(target, inputs, option, value)
        if not force and not (written_by_fuzzyhinf and written_by_fuzzyhinf(target)):
            raise OutputError(option, value, f"a new file, or --force to replace the existing {target} "
                                             f"(not a file fuzzyhinf wrote)")
    _probe_writable(target.parent, option, value)
    return Path(value)


def file_sha256(path: str | os.PathLike) -> str:
    """SHA-256 of a file's bytes, hex (read in 1 MiB blocks)."""
    digest = hashlib.sha256()
    with open(path, "rb") as fh:
        for block in iter(lambda: fh.read(1 << 20), b""):
            digest.update(block)
    return digest.hexdigest()


def _read_manifest(folder: Path) -> dict:
    """The ``name -> SHA-256`` record of :data:`MANIFEST` in ``folder`` (empty when missing or unreadable)."""
    try:
        doc = json.loads((folder / MANIFEST).read_text(encoding="utf-8"))
        files = doc["files"]
        return {str(k): str(v) for k, v in files.items()} if isinstance(files, dict) else {}
    except (OSError, ValueError, KeyError, TypeError, AttributeError):
        return {}


def _read_journal(folder: Path) -> dict:
    """``name -> {SHA-256, ...}`` of the lines of :data:`JOURNAL` in ``folder`` (a torn last line is ignored)."""
    out: dict = {}
    try:
        text = (folder / JOURNAL).read_bytes().decode("utf-8", errors="replace")
    except OSError:
        return out
    for line in text.split("\n"):
        digest, _, name = line.partition(" ")
        if len(digest) == 64 and all(c in "0123456789abcdef" for c in digest) and name:
            out.setdefault(name, set()).add(digest)
    return out


def _ours(folder: Path) -> dict:
    """``name -> {SHA-256, ...}``: every content fuzzyhinf recorded for each file (manifest and journal)."""
    out = _read_journal(folder)
    for name, digest in _read_manifest(folder).items():
        out.setdefault(name, set()).add(digest)
    return out


class OutputFolder:
    """An output folder, checked before any work; on exit it records the files written in it.

    Parameters
    ----------
    path : path-like
        The folder (created when missing, with its parents).
    option : str
        The option that gave ``path``, for the messages.
    names : iterable of str
        The files the command may write, relative to ``path``; shell
        patterns are allowed (``"figures/*.png"``).
    inputs : iterable of path-like
        The command's input files, which must not be among them.
    force : bool
        Allow replacing existing files that fuzzyhinf did not write.

    Raises
    ------
    OutputError
        ``path`` is a file, is not writable, or holds a file the command would
        replace that is an input, or that fuzzyhinf did not write (without
        ``force``).

    Notes
    -----
    Use it as a context manager around the writing: on leaving, also after an
    error, every file matching ``names`` that the command wrote is recorded in
    ``path/`` :data:`MANIFEST` with its SHA-256, so the next run may replace it.
    A file written with :meth:`write_bytes` is recorded before it is written
    (in :data:`JOURNAL`), so it counts as fuzzyhinf's even when the process is
    killed and never leaves the context.
    """

    def __init__(self, path, option: str, names: Iterable[str], *, inputs: Iterable = (), force: bool = False):
        self.path, self.option, self.names = Path(path), option, tuple(names)
        value = os.fspath(path)
        if self.path.exists() and not self.path.is_dir():
            raise OutputError(option, value, f"a folder, not the existing file {self.path}")
        self._kept = self._check_existing(list(inputs), force, value) if self.path.is_dir() else {}
        _probe_writable(self.path, option, value)

    def _matches(self):
        """``(name, path)`` of the existing entries matching ``names``."""
        for pattern in self.names:
            sub = Path(pattern).parent
            folder = self.path / sub
            if os.path.lexists(folder) and not folder.is_dir():
                raise OutputError(self.option, os.fspath(self.path),
                                  f"a folder whose {sub} is a folder (it is a file)")
            if not folder.is_dir():
                continue
            for entry in sorted(folder.iterdir()):
                if fnmatch.fnmatchcase(entry.name, Path(pattern).name):
                    yield (sub / entry.name).as_posix(), entry

    def _check_existing(self, inputs: list, force: bool, value) -> dict:
        """Refuse inputs and foreign files among the files to be replaced; return the foreign ones' hashes."""
        ours, foreign = _ours(self.path), {}
        for name, entry in self._matches():
            if not entry.is_file():
                raise OutputError(self.option, value, f"a folder where {name} can be written (it is a folder "
                                                      f"or a special file)")
            _refuse_input(entry, inputs, self.option, value)
            digest = file_sha256(entry)
            if digest not in ours.get(name, ()):
                foreign[name] = digest
        if foreign and not force:
            shown = ", ".join(list(foreign)[:3]) + (" ..." if len(foreign) > 3 else "")
            raise OutputError(self.option, value, f"a new or empty folder, one fuzzyhinf wrote, or --force to "
                                                  f"replace {shown} (not written by fuzzyhinf, or changed since)")
        return foreign

    def __enter__(self) -> OutputFolder:
        return self

    def _name(self, path) -> str:
        """``path`` (absolute, or relative to the folder) as a name relative to the folder, checked."""
        p = Path(path)
        if p.is_absolute() or p.parts[:len(self.path.parts)] == self.path.parts:  # a path, not a name
            p = Path(os.path.relpath(os.path.abspath(p), os.path.abspath(self.path)))
        name = p.as_posix()
        if not any(fnmatch.fnmatchcase(name, pattern) for pattern in self.names):
            raise ValueError(f"OutputFolder: {name} is not among the files this command writes ({self.names})")
        return name

    def record(self, path, digest: str | None = None) -> None:
        """Record now, in :data:`JOURNAL`, that fuzzyhinf writes ``path`` with SHA-256 ``digest``.

        ``digest`` defaults to the file's present contents.  The line is
        appended and flushed to disk before returning, so the record
        survives a kill of the process.
        """
        name = self._name(path)
        digest = digest or file_sha256(self.path / name)
        self.path.mkdir(parents=True, exist_ok=True)
        fd = os.open(self.path / JOURNAL, os.O_WRONLY | os.O_CREAT | os.O_APPEND | getattr(os, "O_CLOEXEC", 0),
                     0o666)
        try:
            os.write(fd, f"\n{digest} {name}\n".encode())  # a torn earlier line ends here
            os.fsync(fd)
        finally:
            os.close(fd)

    def write_bytes(self, path, data: bytes) -> Path:
        """Write one of the folder's files atomically, recorded first (:meth:`record`): kill-safe.

        Parameters
        ----------
        path : path-like
            Inside the folder (absolute, or relative to it), matching ``names``.
        data : bytes

        Returns
        -------
        Path
            The file written.
        """
        name = self._name(path)
        self.record(name, hashlib.sha256(data).hexdigest())
        return atomic_write_bytes(self.path / name, data)

    def __exit__(self, *exc) -> None:
        if not self.path.is_dir():
            return
        record = _read_manifest(self.path)
        changed = False
        for name, entry in self._matches():
            if entry.is_file():
                digest = file_sha256(entry)
                if self._kept.get(name) != digest and record.get(name) != digest:
                    record[name], changed = digest, True
        if changed:
            doc = {"format": "fuzzyhinf.outputs/1",
                   "about": "files fuzzyhinf wrote in this folder (SHA-256); fuzzyhinf replaces them without "
                            "--force while they are unchanged", "files": dict(sorted(record.items()))}
            atomic_write_text(self.path / MANIFEST, json.dumps(doc, indent=1) + "\n")
        (self.path / JOURNAL).unlink(missing_ok=True)  # every file it lists is in the manifest now
