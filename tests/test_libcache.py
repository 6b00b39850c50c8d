"""The compiled-library cache: names, LRU, modes, the load checks, pruning, the compiler's lifetime.

The tests go through :class:`RK4Integrator` where they can, so that each
one fails on a cache without the property it checks (not on a missing name).
A library's numbers identify it: the loop ``s' = a·s`` compiled for one ``a``
is told from another by the RK4 value of one step, ``1 + ah + (ah)²/2 +
(ah)³/6 + (ah)⁴/24``, computed here by hand.
"""
import hashlib
import os
import shutil
import signal
import stat
import subprocess
import sys
import textwrap
import threading
import time
import warnings
from pathlib import Path

import casadi as ca
import numpy as np
import pytest

from fuzzyhinf.engine import RK4Integrator, find_compiler

HAS_CC = find_compiler() is not None
pytestmark = pytest.mark.skipif(not HAS_CC, reason="no C compiler")
H = 0.01
STEPS = 5


class ScalarLoop:
    """A closed-loop stand-in: s' = a·s (one state), guard 1."""

    def __init__(self, a):
        t, s, p = ca.SX.sym("t"), ca.SX.sym("s"), ca.SX.sym("p", 3)
        self.stage = ca.Function("stage", [t, s, p], [a * s, ca.SX(1.0)])
        self.held_update = ca.Function("held", [s, p], [p[2]])
        self.state_size = 1
        self.state_names = ["x[0]"]


def build(a, cache):
    return RK4Integrator(ScalarLoop(a), H, compile=True, cache=cache)


def final_state(integ):
    return integ.run(np.array([1.0]), 0.0, STEPS, np.zeros(STEPS), np.ones(STEPS), 0.0).states[-1, 0]


def rk4_by_hand(a):
    z = a * H
    return (1 + z + z ** 2 / 2 + z ** 3 / 6 + z ** 4 / 24) ** STEPS


def sha256(path):
    return hashlib.sha256(Path(path).read_bytes()).hexdigest()


def private_dir(path):
    path.mkdir(mode=0o700)
    return path


def plant(folder, name, data, mode=0o755):
    """Put ``data`` as library ``name`` into ``folder``, with a consistent recorded hash."""
    lib = folder / name
    lib.write_bytes(data)
    os.chmod(lib, mode)
    (folder / (name + ".sha256")).write_text(f"{hashlib.sha256(data).hexdigest()}  {name}\n")
    os.chmod(folder / (name + ".sha256"), 0o644)
    return lib


@pytest.fixture
def two_libraries(tmp_path):
    """(name of the a=-1 library, bytes of the a=-2 library), built in a private folder."""
    folder = private_dir(tmp_path / "built")
    first = build(-1.0, folder).library
    second = build(-2.0, folder).library
    assert first.name != second.name
    return first.name, second.read_bytes()


# -- names, reuse, LRU, modes -----------------------------------------------------------------
def test_compiled_library_is_cached(tmp_path):
    i1 = build(-1.0, tmp_path)
    i2 = build(-1.0, tmp_path)
    assert i1.library == i2.library and i1.library.parent == tmp_path and i1.library.exists()
    assert final_state(i2) == pytest.approx(rk4_by_hand(-1.0), rel=1e-14)


def test_native_code_is_cached_per_cpu(tmp_path, monkeypatch):
    from fuzzyhinf.engine import libcache

    a = build(-1.0, tmp_path)
    if a.compile_flags is None or "-march=native" not in a.compile_flags:
        pytest.skip("the compiler refused -march=native")
    monkeypatch.setattr(libcache, "host_cpu", lambda: "another CPU")
    b = build(-1.0, tmp_path)
    assert a.library != b.library and a.library.exists() and b.library.exists()
    monkeypatch.undo()
    assert build(-1.0, tmp_path).library == a.library


def test_cache_keeps_the_most_recently_used_libraries(tmp_path, monkeypatch):
    monkeypatch.setenv("FUZZYHINF_CACHE_MAX", "2")
    first = build(-1.0, tmp_path).library
    os.utime(first, (1e9, 1e9))
    second = build(-2.0, tmp_path).library
    os.utime(second, (1e9 + 1, 1e9 + 1))
    assert build(-1.0, tmp_path).library == first  # a hit: now the most recent
    third = build(-3.0, tmp_path).library
    left = sorted(p.name for p in tmp_path.glob("fzh_*.so"))
    assert left == sorted([first.name, third.name]) and not second.exists()
    assert not Path(str(second) + ".sha256").exists()
    monkeypatch.setenv("FUZZYHINF_CACHE_MAX", "zero")
    before = sorted(os.listdir(tmp_path))
    with pytest.raises(ValueError, match="FUZZYHINF_CACHE_MAX"):
        build(-4.0, tmp_path)
    assert sorted(os.listdir(tmp_path)) == before  # refused before compiling anything


@pytest.mark.parametrize("umask, expected", [(0o027, 0o750), (0o022, 0o755), (0o002, 0o755)],
                         ids=["027", "022", "002"])
def test_new_library_mode_is_the_umask_s_and_the_umask_is_never_set(tmp_path, monkeypatch, umask, expected):
    # 0777 minus the umask, without group/other write (which the load check refuses)
    old = os.umask(umask)
    try:
        def no_umask(*args):
            raise AssertionError("os.umask called: the process-wide umask must not be flipped")

        monkeypatch.setattr(os, "umask", no_umask)
        lib = build(-1.0, private_dir(tmp_path / "cache")).library
        monkeypatch.undo()
    finally:
        os.umask(old)
    assert stat.S_IMODE(lib.stat().st_mode) == expected
    assert stat.S_IMODE(Path(str(lib) + ".sha256").stat().st_mode) == expected & 0o666


# -- what is never loaded ---------------------------------------------------------------------
def test_a_tampered_library_is_never_loaded(tmp_path, two_libraries):
    name, other = two_libraries
    folder = private_dir(tmp_path / "cache")
    good = build(-1.0, private_dir(tmp_path / "source")).library
    lib = folder / name
    lib.write_bytes(other)  # the a=-2 code under the a=-1 name, with a=-1's recorded hash
    os.chmod(lib, 0o755)
    if Path(str(good) + ".sha256").exists():
        shutil.copy(str(good) + ".sha256", str(lib) + ".sha256")
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        integ = build(-1.0, folder)
    assert final_state(integ) == pytest.approx(rk4_by_hand(-1.0), rel=1e-14)  # not rk4_by_hand(-2)
    assert integ.library == lib and sha256(lib) != hashlib.sha256(other).hexdigest()
    assert sha256(lib) == Path(str(lib) + ".sha256").read_text().split()[0]  # rebuilt, recorded anew
    assert any(str(lib) in str(w.message) and "SHA-256" in str(w.message) for w in caught)


def test_a_library_writable_by_others_is_never_loaded(tmp_path, two_libraries):
    name, other = two_libraries
    folder = private_dir(tmp_path / "cache")
    lib = plant(folder, name, other, mode=0o777)  # hash consistent, but anybody could have written it
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        integ = build(-1.0, folder)
    assert final_state(integ) == pytest.approx(rk4_by_hand(-1.0), rel=1e-14)
    assert stat.S_IMODE(lib.stat().st_mode) & 0o022 == 0
    assert any("writable by group or others" in str(w.message) for w in caught)


def test_a_folder_writable_by_others_is_not_used(tmp_path, two_libraries, monkeypatch):
    name, other = two_libraries
    shared = tmp_path / "shared"
    shared.mkdir()
    os.chmod(shared, 0o777)
    plant(shared, name, other)  # a consistent library and hash, planted by "another user"
    monkeypatch.setenv("FUZZYHINF_CACHE", str(shared))
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        integ = RK4Integrator(ScalarLoop(-1.0), H, compile=True)
    assert final_state(integ) == pytest.approx(rk4_by_hand(-1.0), rel=1e-14)
    assert integ.library.parent != shared
    messages = [str(w.message) for w in caught]
    assert any(str(shared) in m and "writable by group or others" in m and "FUZZYHINF_CACHE" in m
               for m in messages), messages


def test_load_library_names_the_path_and_the_problem(tmp_path):
    from fuzzyhinf.engine.libcache import load_library

    lib = build(-1.0, tmp_path).library
    copy = private_dir(tmp_path / "copy") / lib.name
    shutil.copy(lib, copy)
    shutil.copy(str(lib) + ".sha256", str(copy) + ".sha256")
    load_library(copy)  # intact: loads
    with open(copy, "ab") as fh:
        fh.write(b"\0")
    with pytest.raises(PermissionError, match="SHA-256") as err:
        load_library(copy)
    assert str(copy) in str(err.value)


# -- pruning ----------------------------------------------------------------------------------
def test_pruning_never_deletes_files_the_cache_did_not_write(tmp_path, monkeypatch):
    monkeypatch.setenv("FUZZYHINF_CACHE_MAX", "1")
    foreign = [tmp_path / "fzh_notes.so", tmp_path / "fzh_rk4-0123456789abcdef01234567.so",
               tmp_path / "mine.so"]
    for path in foreign:
        path.write_text("not the cache's\n")
        os.utime(path, (1e9, 1e9))  # older than anything the cache writes
    (tmp_path / ".build-mine").mkdir()
    first = build(-1.0, tmp_path).library
    os.utime(first, (1e9 + 1, 1e9 + 1))
    killed = tmp_path / f".build-{first.name}-x1y2z3"  # what a killed build leaves
    killed.mkdir()
    (killed / "half.c").write_text("/* ... */")
    second = build(-2.0, tmp_path).library
    assert all(path.exists() for path in foreign) and (tmp_path / ".build-mine").is_dir()
    assert second.exists() and not first.exists()  # the limit still holds for the cache's own
    assert not killed.exists() and not Path(str(first) + ".lock").exists()


def test_pruning_skips_a_library_another_process_is_loading(tmp_path, monkeypatch):
    monkeypatch.setenv("FUZZYHINF_CACHE_MAX", "1")
    first = build(-1.0, tmp_path).library
    os.utime(first, (1e9, 1e9))
    holder = subprocess.Popen(
        [sys.executable, "-c", textwrap.dedent("""
            import fcntl, sys
            fh = open(sys.argv[1], "a")
            fcntl.flock(fh, fcntl.LOCK_SH)
            print("locked", flush=True)
            sys.stdin.read()
        """), str(first) + ".lock"], stdin=subprocess.PIPE, stdout=subprocess.PIPE, text=True)
    try:
        assert holder.stdout.readline().strip() == "locked"
        build(-2.0, tmp_path)
        assert first.exists() and Path(str(first) + ".sha256").exists()
    finally:
        holder.stdin.close()
        holder.wait()
    third = build(-3.0, tmp_path).library  # released: now the oldest goes
    assert not first.exists() and third.exists()


# -- threads ----------------------------------------------------------------------------------
def test_threads_compiling_the_same_source_share_one_intact_library(tmp_path):
    from fuzzyhinf.engine.libcache import compiled_library

    source = b"double fzh_answer(void) { return 42.0; }\n"
    results, errors = [], []

    def work():
        try:
            results.append(compiled_library(source, find_compiler(), ("-O1",), tmp_path, prefix="fzh_test"))
        except BaseException as exc:  # reported below
            errors.append(exc)

    threads = [threading.Thread(target=work) for _ in range(4)]
    for t in threads:
        t.start()
    for t in threads:
        t.join()
    assert not errors
    assert len({r.path for r in results}) == 1
    path = results[0].path
    assert sha256(path) == Path(str(path) + ".sha256").read_text().split()[0]
    fun = results[0].handle.fzh_answer
    fun.restype = __import__("ctypes").c_double
    assert fun() == 42.0
    assert sorted(p.name for p in tmp_path.iterdir()) == sorted(
        [path.name, path.name + ".sha256", path.name + ".lock"])  # no build folders left


# -- the compiler's lifetime ------------------------------------------------------------------
def _alive(pid):
    try:
        with open(f"/proc/{pid}/stat") as fh:
            return fh.read().rpartition(")")[2].split()[0] != "Z"  # a zombie has ended
    except FileNotFoundError:
        return False
    except OSError:
        try:
            os.kill(pid, 0)
        except ProcessLookupError:
            return False
        return True


def _wait_for(condition, what, limit=120.0):
    # a guard against hanging, not a speed requirement
    deadline = time.monotonic() + limit
    while not condition():
        if time.monotonic() > deadline:
            raise AssertionError(f"gave up waiting for {what}")
        time.sleep(0.05)


@pytest.mark.skipif(not sys.platform.startswith("linux"), reason="parent-death signal is Linux only")
@pytest.mark.parametrize("sig", [signal.SIGINT, signal.SIGTERM, signal.SIGKILL], ids=lambda s: s.name)
def test_the_compiler_dies_with_the_command(tmp_path, sig):
    # a fake compiler that, like gcc, works through a subprocess (cc1): both must go
    pids = tmp_path / "pids"
    fake = tmp_path / "fake-cc"
    fake.write_text(textwrap.dedent(f"""\
        #!/bin/sh
        sleep 1000 &
        echo $$ $! > {pids}.tmp
        mv {pids}.tmp {pids}
        wait
        """))
    fake.chmod(0o755)
    child = subprocess.Popen(
        [sys.executable, "-c", textwrap.dedent(f"""
            import sys
            sys.path.insert(0, {str(Path(__file__).parent)!r})
            from test_libcache import ScalarLoop, H
            from fuzzyhinf.engine import RK4Integrator
            RK4Integrator(ScalarLoop(-1.0), H, compile=True, cache={str(tmp_path / 'cache')!r})
        """)], env={**os.environ, "CC": str(fake)}, cwd=tmp_path,
        stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    compiler = []
    try:
        _wait_for(lambda: pids.exists() or child.poll() is not None, "the fake compiler to start")
        assert child.poll() is None, "the command ended before the compiler started"
        compiler = [int(p) for p in pids.read_text().split()]
        assert all(_alive(p) for p in compiler)
        child.send_signal(sig)
        child.wait()
        _wait_for(lambda: not any(_alive(p) for p in compiler), "the compiler to be killed", limit=30.0)
    finally:
        child.kill()
        child.wait()
        for pid in compiler:
            try:
                os.kill(pid, signal.SIGKILL)
            except ProcessLookupError:
                pass
