"""The compiled-library cache: compile C once, verify it, load it safely.

:func:`compiled_library` turns a C source into a loaded shared library
(``ctypes.CDLL``) and keeps the library on disk, so the same source loads
instantly next time.  It holds no model: :mod:`fuzzyhinf.integrator`
generates the C of a closed loop and hands it over.

Folder and names
----------------
Libraries live in :func:`cache_dir`: ``$FUZZYHINF_CACHE``, else
``$XDG_CACHE_HOME/fuzzyhinf``, else ``~/.cache/fuzzyhinf`` (created with
mode 0700).  A library is named ``PREFIX-<24 hex>.so``, the hex being the
SHA-256 of the source, the compiler command and, for ``-march=native``, the
host CPU (:func:`host_cpu`); next to it the cache writes

- ``NAME.so.sha256``: the SHA-256 of the library's bytes when it was built
  (``sha256sum`` format, written atomically), and
- ``NAME.so.lock``: an empty file for ``flock``.

Security
--------
A library is loaded only when

- the folder is owned by the current user or root and is not writable by
  group or others (not even with the sticky bit, as in ``/tmp``);
- the library and its ``.sha256`` are regular files (not symbolic links)
  with the same owner rule and not writable by group or others; and
- the SHA-256 of its bytes equals the recorded one (checked right before
  ``ctypes.CDLL``, under the library's lock, so no cooperating process can
  replace it in between).

An unsafe folder is not used at all: a :class:`CacheWarning` names the
folder and what is wrong, and the library is compiled into a private
temporary folder of the process (deleted at exit) instead, so the command
still runs, only without a persistent cache, until ``$FUZZYHINF_CACHE``
names a folder only you can write to (or the folder's mode is fixed).  A
library in a safe folder whose bytes or mode fail the checks (or that has
no recorded hash) is never loaded: a :class:`CacheWarning` names it, and a
freshly compiled library replaces it.

New libraries get the usual mode of an executable, 0777 minus the umask
(the compiler creates them in a private build folder inside the cache and
the kernel applies the umask; the umask is never read by setting it),
without the group and other write bits, which the load check refuses.

Concurrency and pruning
-----------------------
A process holds a shared ``flock`` on ``NAME.so.lock`` from the moment it
looks a library up until it has loaded it; building takes the lock
exclusively (so two processes or threads never compile the same library at
once: the second waits and loads the first one's).  The folder keeps the
:func:`cache_limit` (``$FUZZYHINF_CACHE_MAX``, default 256) most recently
used libraries (a use refreshes the modification time); writing a new one
deletes the oldest beyond the limit, but only libraries the cache wrote
(name ``PREFIX-<24 hex>.so`` with a ``.sha256`` beside it) and only those
whose lock it gets at once (a library another process is about to load is
skipped); it also removes the build folders of killed builds and the lock
files of deleted libraries, when their lock is free.  Libraries of
fuzzyhinf versions before the ``.sha256`` files are neither used nor
deleted.  A process that has a library loaded keeps its
mapping when the file is deleted.

The compiler
------------
:func:`run_compiler` runs the compiler in its own process group and kills
the group on any exception, KeyboardInterrupt included.  On Linux it runs
under a ``/bin/sh`` supervisor that gets SIGTERM when the Python thread that
started it dies (``PR_SET_PDEATHSIG``) and then kills the whole group, so a
killed Python (even with SIGKILL) takes the compiler and its subprocesses
(``cc1``, ``as``, ``ld``) with it.
"""
from __future__ import annotations

import atexit
import ctypes
import hashlib
import os
import platform
import re
import shutil
import signal
import stat
import subprocess
import sys
import tempfile
import threading
import warnings
from contextlib import contextmanager
from dataclasses import dataclass
from pathlib import Path

try:
    import fcntl
except ImportError:  # not POSIX: no cross-process locks
    fcntl = None

from .files import atomic_write_bytes, file_sha256

__all__ = ["cache_dir", "cache_limit", "find_compiler", "host_cpu", "compiled_library", "load_library",
           "prune_cache", "run_compiler", "unsafe_reason", "library_name", "lock_path", "hash_path",
           "CompiledLibrary", "CacheWarning", "CACHE_MAX_DEFAULT", "DEFAULT_OPTIMIZATION_FLAGS",
           "PORTABLE_OPTIMIZATION_FLAGS", "LINK_FLAGS"]

#: Optimisation flags of the generated C.  No FMA contraction (so the numbers equal the
#: CasADi virtual machine's), direct calls inside the library, code for the host CPU.
DEFAULT_OPTIMIZATION_FLAGS = ("-O3", "-ffp-contract=off", "-fno-semantic-interposition", "-march=native")
#: What is tried when the compiler refuses the default flags.
PORTABLE_OPTIMIZATION_FLAGS = ("-O2", "-ffp-contract=off")
#: Flags that make a shared library (``-pthread``: the batch driver runs threads, POSIX only).
LINK_FLAGS = ("-fPIC", "-shared", "-pthread")
#: Default number of compiled libraries the cache folder keeps (``$FUZZYHINF_CACHE_MAX``).
CACHE_MAX_DEFAULT = 256
#: Part of every library's name hash: libraries of the cache layout before the
#: ``.sha256`` files get other names and are never loaded.
_LAYOUT = b"fuzzyhinf-libcache-2"
_NAME = re.compile(r"[A-Za-z0-9_]+-[0-9a-f]{24}\.so")


class CacheWarning(RuntimeWarning):
    """A cache folder or library was refused (the run goes on without it)."""


@dataclass(frozen=True)
class CompiledLibrary:
    """A verified, loaded library: its ``path``, the ``flags`` it was compiled with, the ``handle``."""

    path: Path
    flags: tuple
    handle: ctypes.CDLL


# -- where, how many, which compiler ------------------------------------------------------------
def cache_dir() -> Path:
    """Folder of the compiled-library cache (see the module docstring)."""
    env = os.environ.get("FUZZYHINF_CACHE")
    if env:
        return Path(env)
    base = os.environ.get("XDG_CACHE_HOME") or os.path.join(os.path.expanduser("~"), ".cache")
    return Path(base) / "fuzzyhinf"


def cache_limit() -> int:
    """How many libraries the cache keeps: ``$FUZZYHINF_CACHE_MAX``, default 256."""
    raw = os.environ.get("FUZZYHINF_CACHE_MAX")
    if raw is None or not raw.strip():
        return CACHE_MAX_DEFAULT
    try:
        value = int(raw)
    except ValueError:
        raise ValueError(f"FUZZYHINF_CACHE_MAX = {raw!r}: expected a positive integer") from None
    if value < 1:
        raise ValueError(f"FUZZYHINF_CACHE_MAX = {raw!r}: expected a positive integer")
    return value


def find_compiler() -> str | None:
    """The C compiler to use: ``$CC``, else ``gcc``, else ``cc``; None when there is none."""
    cc = os.environ.get("CC")
    if cc and shutil.which(cc):
        return shutil.which(cc)
    for name in ("gcc", "cc"):
        path = shutil.which(name)
        if path:
            return path
    return None


def host_cpu() -> str:
    """A fingerprint of the host CPU (model and instruction-set flags).

    Part of a library's cache name when it is compiled with ``-march=native``,
    so that a cache folder shared between machines never hands one machine
    code for another's CPU.
    """
    fields = {}
    try:
        with open("/proc/cpuinfo", encoding="utf-8", errors="replace") as fh:
            for line in fh:
                key, _, value = line.partition(":")
                key = key.strip()
                if key in ("vendor_id", "model name", "flags", "Features", "CPU part") and key not in fields:
                    fields[key] = value.strip()
    except OSError:
        pass
    if not fields:
        fields = {"processor": platform.processor(), "machine": platform.machine()}
    return platform.machine() + ";" + ";".join(f"{k}={v}" for k, v in sorted(fields.items()))


def library_name(source: bytes, compiler: str, flags, prefix: str = "fzh_rk4", libraries=()) -> str:
    """``PREFIX-<24 hex>.so``: the cache name of ``source`` compiled by ``compiler`` with ``flags``
    (and linked with the static ``libraries``, paths)."""
    command = (os.path.basename(compiler),) + tuple(flags) + LINK_FLAGS + tuple(str(x) for x in libraries)
    key = " ".join(command) + ("\0" + host_cpu() if "-march=native" in flags else "")
    digest = hashlib.sha256(_LAYOUT + b"\0" + source + b"\0" + key.encode())
    return f"{prefix}-{digest.hexdigest()[:24]}.so"


def lock_path(library: Path) -> Path:
    """``NAME.so.lock``, the file a process ``flock``\\ s while it uses ``NAME.so``."""
    return library.with_name(library.name + ".lock")


def hash_path(library: Path) -> Path:
    """``NAME.so.sha256``, the SHA-256 of ``NAME.so`` recorded when it was built."""
    return library.with_name(library.name + ".sha256")


# -- safety checks ------------------------------------------------------------------------------
def _owner_and_mode_problem(st: os.stat_result) -> str | None:
    if hasattr(os, "getuid") and st.st_uid not in (os.getuid(), 0):
        return f"owned by another user (uid {st.st_uid})"
    if stat.S_IMODE(st.st_mode) & 0o022:
        return f"writable by group or others (mode 0o{stat.S_IMODE(st.st_mode):03o})"
    return None


def unsafe_reason(path: Path, folder: bool = False) -> str | None:
    """Why ``path`` must not be trusted, or None when it is safe (see the module docstring).

    A folder is checked where it points; a file must be a regular file, not
    a symbolic link.
    """
    try:
        st = os.stat(path) if folder else os.lstat(path)
    except FileNotFoundError:
        return "missing"
    if folder and not stat.S_ISDIR(st.st_mode):
        return "not a folder"
    if not folder and not stat.S_ISREG(st.st_mode):
        return "not a regular file (a symbolic link or special file)"
    return _owner_and_mode_problem(st)


def _recorded_hash(library: Path) -> str | None:
    try:
        text = hash_path(library).read_text(encoding="ascii", errors="replace")
    except FileNotFoundError:
        return None
    fields = text.split()
    return fields[0].lower() if fields else ""


def _library_problem(library: Path) -> str | None:
    """Why the existing ``library`` must not be loaded, or None when it may."""
    for path in (library, hash_path(library)):
        reason = unsafe_reason(path)
        if reason == "missing" and path != library:
            return "no recorded SHA-256 (NAME.so.sha256 is missing)"
        if reason:
            return f"{path.name} is {reason}"
    recorded, actual = _recorded_hash(library), file_sha256(library)
    if recorded != actual:
        return f"its SHA-256 {actual[:16]}... differs from the recorded {recorded[:16]}..."
    return None


def load_library(path) -> ctypes.CDLL:
    """Load a library of the cache after the checks of the module docstring.

    Raises
    ------
    PermissionError
        The folder, the library or its recorded hash fails a check (the
        message names the path and what is wrong).
    FileNotFoundError
        No such library.
    """
    path = Path(path)
    reason = unsafe_reason(path.parent, folder=True)
    if reason:
        raise PermissionError(f"not loading {path}: the folder {path.parent} is {reason}; "
                              "set FUZZYHINF_CACHE to a folder only you can write to")
    with _library_lock(path, exclusive=False):
        if not path.exists():
            raise FileNotFoundError(f"no compiled library {path}")
        problem = _library_problem(path)
        if problem:
            raise PermissionError(f"not loading {path}: {problem}")
        return ctypes.CDLL(str(path))


# -- locks --------------------------------------------------------------------------------------
def _lock(library: Path, exclusive: bool, blocking: bool = True) -> int | None:
    """``flock`` ``NAME.so.lock``; the descriptor, or None when a non-blocking lock is taken.

    -1 means "no lock possible" (no ``fcntl``, or a read-only folder, which
    only its owner can prune) and is returned to blocking callers only.  A
    lock file deleted by a pruner while we waited is opened afresh.
    """
    if fcntl is None:
        return -1
    path = lock_path(library)
    op = (fcntl.LOCK_EX if exclusive else fcntl.LOCK_SH) | (0 if blocking else fcntl.LOCK_NB)
    flags = os.O_RDONLY | os.O_CREAT | getattr(os, "O_CLOEXEC", 0) | getattr(os, "O_NOFOLLOW", 0)
    while True:
        try:
            fd = os.open(path, flags, 0o644)
        except OSError:
            return -1 if blocking else None
        try:
            fcntl.flock(fd, op)
            held = os.fstat(fd)
            now = os.stat(path)
        except BlockingIOError:
            os.close(fd)
            return None
        except FileNotFoundError:
            os.close(fd)
            continue
        except BaseException:
            os.close(fd)
            raise
        if (held.st_dev, held.st_ino) == (now.st_dev, now.st_ino):
            return fd
        os.close(fd)


@contextmanager
def _library_lock(library: Path, exclusive: bool):
    """Hold ``library``'s lock (shared or exclusive) for the ``with`` block."""
    fd = _lock(library, exclusive)
    try:
        yield
    finally:
        if fd is not None and fd >= 0:
            os.close(fd)


# -- folders ------------------------------------------------------------------------------------
_PRIVATE: dict = {}
_PRIVATE_LOCK = threading.Lock()


def _private_folder() -> Path:
    """This process's own temporary cache folder (mode 0700, deleted at exit)."""
    with _PRIVATE_LOCK:
        if "path" not in _PRIVATE:
            _PRIVATE["path"] = Path(tempfile.mkdtemp(prefix="fuzzyhinf-cache-"))
            atexit.register(shutil.rmtree, _PRIVATE["path"], True)
        return _PRIVATE["path"]


def _refuse_folder(folder: Path, reason: str) -> Path:
    private = _private_folder()
    warnings.warn(CacheWarning(
        f"fuzzyhinf: not using the library cache {folder}: the folder is {reason}; compiling into "
        f"the private temporary folder {private} instead (deleted at exit). Set FUZZYHINF_CACHE to "
        "a folder that you own and only you can write to."), stacklevel=4)
    return private


def _usable_folder(folder: Path) -> Path:
    """``folder`` when it is safe (created with mode 0700 when missing), else the private folder."""
    try:
        folder.mkdir(parents=True, exist_ok=True, mode=0o700)
        reason = unsafe_reason(folder, folder=True)
    except OSError as exc:
        reason = f"not usable ({exc.strerror or exc})"
    return folder if reason is None else _refuse_folder(folder, reason)


# -- look up, build, load -----------------------------------------------------------------------
def _load_checked(path: Path, warn: bool) -> ctypes.CDLL | None:
    """The loaded library at ``path`` when it passes the checks, else None (caller holds its lock)."""
    if not os.path.lexists(path):
        return None
    problem = _library_problem(path)
    if problem:
        if warn:
            warnings.warn(CacheWarning(f"fuzzyhinf: not loading the cached library {path}: {problem}; "
                                       "compiling a fresh one that replaces it"), stacklevel=4)
        return None
    return ctypes.CDLL(str(path))


def _touch(path: Path) -> None:
    """Mark a library as just used (its mtime orders the pruning)."""
    try:
        os.utime(path)
    except OSError:  # a read-only shared cache: the order is then by creation
        pass


def _build(path: Path, source: bytes, compiler: str, flags: tuple, libraries=()) -> str | None:
    """Compile ``source`` into ``path`` with its ``.sha256``; None, or the compiler's complaint.

    The compiler writes into a private build folder next to ``path`` (so the
    kernel gives the file the umask's mode); the group/other write bits are
    cleared, the hash written, and the library renamed into place.  The
    caller holds the exclusive lock.
    """
    with tempfile.TemporaryDirectory(prefix=f".build-{path.name}-", dir=path.parent) as tmp:
        src = Path(tmp, path.stem + ".c")
        src.write_bytes(source)
        out = Path(tmp, path.name)
        proc = run_compiler([compiler, *flags, *LINK_FLAGS, str(src), *map(str, libraries), "-o", str(out), "-lm"])
        if proc.returncode != 0 or not out.is_file():
            return proc.stderr[-2000:] or f"exit status {proc.returncode}"
        mode = stat.S_IMODE(out.stat().st_mode) & ~0o022
        os.chmod(out, mode)
        atomic_write_bytes(hash_path(path), f"{file_sha256(out)}  {path.name}\n".encode("ascii"), mode=mode & 0o666)
        os.replace(out, path)
    return None


def _cached_or_built(path: Path, source: bytes, compiler: str, flags: tuple, may_build: bool, libraries=()):
    """``(handle, built, error)``: the library at ``path``, loaded, compiled first when needed.

    ``handle`` is None when compiling failed (``error`` says why) or, with
    ``may_build`` false, when there is no usable library.
    """
    with _library_lock(path, exclusive=False):
        handle = _load_checked(path, warn=True)
        if handle is not None:
            _touch(path)
            return handle, False, ""
    if not may_build:
        return None, False, ""
    with _library_lock(path, exclusive=True):
        handle = _load_checked(path, warn=False)  # another process may have built it meanwhile
        if handle is not None:
            return handle, False, ""
        error = _build(path, source, compiler, flags, libraries)
        if error is not None:
            return None, False, error
        handle = _load_checked(path, warn=False)
        return handle, True, "" if handle is not None else f"{path}: {_library_problem(path)}"


def compiled_library(source: bytes, compiler: str, flags=DEFAULT_OPTIMIZATION_FLAGS, directory=None,
                     prefix: str = "fzh_rk4", libraries=()) -> CompiledLibrary:
    """``source`` compiled into a shared library of the cache, verified and loaded.

    Parameters
    ----------
    source : bytes
        A complete C translation unit.
    compiler : str
        The C compiler (:func:`find_compiler`).
    flags : sequence of str, default DEFAULT_OPTIMIZATION_FLAGS
        Flags before :data:`LINK_FLAGS`; when the compiler refuses them,
        :data:`PORTABLE_OPTIMIZATION_FLAGS` are tried.
    directory : path-like, optional
        The cache folder (default :func:`cache_dir`); an unsafe one is
        replaced by a private temporary folder, with a :class:`CacheWarning`.
    prefix : str, default "fzh_rk4"
        Start of the library's file name.
    libraries : sequence of path-like, default ()
        Static libraries linked in after the source (part of the cache key; a
        library whose contents change with a package version needs that
        version in ``source`` too).

    Raises
    ------
    ValueError
        ``$FUZZYHINF_CACHE_MAX`` is not a positive integer (before compiling).
    RuntimeError
        The compiler failed with every set of flags (its messages attached).
    """
    limit = cache_limit()
    folder = _usable_folder(Path(directory) if directory is not None else cache_dir())
    attempts = [tuple(flags)] + ([PORTABLE_OPTIMIZATION_FLAGS] if tuple(flags) != PORTABLE_OPTIMIZATION_FLAGS else [])
    errors = []
    for opt in attempts:
        path = folder / library_name(source, compiler, opt, prefix, libraries)
        handle, built, error = _cached_or_built(path, source, compiler, opt, os.access(folder, os.W_OK | os.X_OK),
                                                libraries)
        if handle is None and not error:  # a read-only folder without this library
            folder = _refuse_folder(folder, "not writable")
            path = folder / path.name
            handle, built, error = _cached_or_built(path, source, compiler, opt, True, libraries)
        if handle is not None:
            if built:
                prune_cache(folder, limit, keep=path)
            return CompiledLibrary(path, opt, handle)
        errors.append(f"{' '.join(opt)}: {error}")
    raise RuntimeError(f"compiling failed ({compiler}): " + "\n".join(errors))


# -- pruning ------------------------------------------------------------------------------------
def _delete_unlocked(library: Path, paths) -> bool:
    """Delete ``paths`` if ``library``'s lock is free at once (nobody is using or building it)."""
    fd = _lock(library, exclusive=True, blocking=False)
    if fd is None:
        return False
    try:
        for p in paths:
            if p.is_dir() and not p.is_symlink():
                shutil.rmtree(p, ignore_errors=True)
            else:
                p.unlink(missing_ok=True)
        return True
    except OSError:
        return False
    finally:
        if fd >= 0:
            os.close(fd)


def _remove_leftovers(folder: Path) -> None:
    """Build folders of killed builds and lock files of libraries that are gone (when unlocked)."""
    for build in folder.glob(".build-*"):
        name = build.name[len(".build-"):].rpartition("-")[0]
        if _NAME.fullmatch(name):
            _delete_unlocked(folder / name, [build])
    for lock in folder.glob("*.so.lock"):
        library = folder / lock.name[:-len(".lock")]
        if _NAME.fullmatch(library.name) and not os.path.lexists(library):
            _delete_unlocked(library, [lock])


def prune_cache(directory, limit: int, keep=None) -> list[Path]:
    """Delete the least recently used libraries of ``directory`` beyond ``limit``.

    Only libraries the cache wrote are counted and deleted (name
    ``PREFIX-<24 hex>.so`` with a ``.sha256`` beside it), never ``keep``,
    and never one whose lock another process holds (it may be about to load
    it).  The build folders of killed builds and the lock files of deleted
    libraries go too.  Returns the deleted libraries.
    """
    folder = Path(directory)
    entries = []
    for path in folder.glob("*.so"):
        if _NAME.fullmatch(path.name) and hash_path(path).is_file():
            try:
                entries.append((path.stat().st_mtime, path))
            except OSError:
                continue
    entries.sort(key=lambda e: e[0], reverse=True)
    removed = [path for _, path in entries[limit:]
               if (keep is None or path != Path(keep))
               and _delete_unlocked(path, [path, hash_path(path), lock_path(path)])]
    _remove_leftovers(folder)
    return removed


# -- the compiler -------------------------------------------------------------------------------
#: The Linux supervisor: on SIGTERM (sent by the kernel when the Python thread that
#: started it dies) it kills its whole process group, the compiler's subprocesses included.
_SUPERVISOR = 'trap "trap - TERM; kill -9 0" TERM\n"$@" &\nwait $!\n'


def _parent_death_signal():
    """A ``preexec_fn`` asking Linux for SIGTERM when the parent dies; None elsewhere."""
    if not sys.platform.startswith("linux") or not os.path.exists("/bin/sh"):
        return None
    try:
        prctl = ctypes.CDLL(None, use_errno=True).prctl
    except (OSError, AttributeError):
        return None
    parent, sigterm = os.getpid(), int(signal.SIGTERM)

    def preexec():
        prctl(1, sigterm, 0, 0, 0)  # PR_SET_PDEATHSIG
        if os.getppid() != parent:  # the parent died before the prctl
            os._exit(1)

    return preexec


def run_compiler(command, cwd=None, timeout: float | None = None) -> subprocess.CompletedProcess:
    """Run ``command`` (a compiler) so that it never outlives the caller.

    Own process group (session), killed as a group on any exception
    (KeyboardInterrupt included) and after ``timeout`` seconds (then
    :class:`subprocess.TimeoutExpired` is raised; None: no limit); on Linux
    under a ``/bin/sh`` supervisor with ``PR_SET_PDEATHSIG`` that kills the
    group when Python dies.  Returns the completed process (stdout and stderr
    as text).
    """
    preexec = _parent_death_signal()
    argv = ["/bin/sh", "-c", _SUPERVISOR, "fuzzyhinf-compiler", *command] if preexec else list(command)
    posix = os.name == "posix"
    with subprocess.Popen(argv, stdin=subprocess.DEVNULL, stdout=subprocess.PIPE, stderr=subprocess.PIPE,
                          text=True, errors="replace", cwd=cwd, start_new_session=posix,
                          preexec_fn=preexec) as proc:
        try:
            out, err = proc.communicate(timeout=timeout)
        except BaseException:
            try:
                os.killpg(proc.pid, signal.SIGKILL) if posix else proc.kill()
            except ProcessLookupError:
                pass
            proc.wait()
            raise
    return subprocess.CompletedProcess(list(command), proc.returncode, out, err)
