"""The C compiler of the engine: which one, with which flags, run so that it never outlives us.

Every compiler call of the package goes through :func:`run_compiler` (the
library cache, the C and FMU exports and their tests): the compiler runs in
its own process group, under a time limit, and the group is killed on any
exception, KeyboardInterrupt included, and on Linux when Python itself dies
(a ``/bin/sh`` supervisor that gets SIGTERM from ``PR_SET_PDEATHSIG``).
"""
from __future__ import annotations

import ctypes
import os
import platform
import shutil
import signal
import subprocess
import sys

__all__ = ["find_compiler", "host_cpu", "run_compiler", "CompilerTimeout", "DEFAULT_OPTIMIZATION_FLAGS",
           "PORTABLE_OPTIMIZATION_FLAGS", "LINK_FLAGS", "COMPILE_TIMEOUT"]

#: Optimisation flags of the generated C.  No FMA contraction (so the numbers equal the
#: CasADi virtual machine's), direct calls inside the library, code for the host CPU.
DEFAULT_OPTIMIZATION_FLAGS = ("-O3", "-ffp-contract=off", "-fno-semantic-interposition", "-march=native")
#: What is tried when the compiler refuses the default flags.
PORTABLE_OPTIMIZATION_FLAGS = ("-O2", "-ffp-contract=off")
#: Flags that make a shared library (``-pthread``: the batch driver runs threads, POSIX only).
LINK_FLAGS = ("-fPIC", "-shared", "-pthread")
#: Seconds a compiler call may take before its process group is killed (:func:`run_compiler`).
COMPILE_TIMEOUT = 900.0


class CompilerTimeout(RuntimeError):
    """A compiler call took longer than its time limit (its process group was killed)."""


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


def run_compiler(command, cwd=None, timeout: float | None = COMPILE_TIMEOUT) -> subprocess.CompletedProcess:
    """Run ``command`` (a compiler, ``make``, an emulator ...) so that it never outlives the caller.

    Own process group (session), killed as a group on any exception
    (KeyboardInterrupt included) and after ``timeout`` seconds
    (:class:`CompilerTimeout`; None: no limit); on Linux under a ``/bin/sh``
    supervisor with ``PR_SET_PDEATHSIG`` that kills the group when Python
    dies.  Returns the completed process (stdout and stderr as text).
    """
    preexec = _parent_death_signal()
    argv = ["/bin/sh", "-c", _SUPERVISOR, "fuzzyhinf-compiler", *command] if preexec else list(command)
    posix = os.name == "posix"
    with subprocess.Popen(argv, stdin=subprocess.DEVNULL, stdout=subprocess.PIPE, stderr=subprocess.PIPE,
                          text=True, errors="replace", cwd=cwd, start_new_session=posix,
                          preexec_fn=preexec) as proc:
        try:
            out, err = proc.communicate(timeout=timeout)
        except subprocess.TimeoutExpired:
            _kill_group(proc, posix)
            raise CompilerTimeout(f"{os.path.basename(str(command[0]))} took longer than {timeout:g} s; "
                                  "its processes were killed") from None
        except BaseException:
            try:
                os.killpg(proc.pid, signal.SIGKILL) if posix else proc.kill()
            except ProcessLookupError:
                pass
            proc.wait()
            raise
    return subprocess.CompletedProcess(list(command), proc.returncode, out, err)


def _kill_group(proc, posix: bool) -> None:
    """Kill ``proc``'s process group (it ran in a session of its own) and reap it."""
    try:
        os.killpg(proc.pid, signal.SIGKILL) if posix else proc.kill()
    except ProcessLookupError:
        pass
    proc.wait()
