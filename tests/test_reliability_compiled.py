"""A process near the kernel's limit on memory mappings (issue 28, experiments/fuzz.py seed 1):
XLA's compiled programs each hold 25-50 mappings, and a process that reached
``vm.max_map_count`` died of a segmentation fault in LLVM ("Cannot allocate memory") when
``nssjax.run`` compiled the next kernel. ``nssjax.compiled.ensure_map_headroom`` drops JAX's
compiled programs first."""

from __future__ import annotations

import subprocess
import sys
import textwrap

import jax
import jax.numpy as jnp
import pytest

import nssjax.compiled as compiled

LINUX_MAPS = compiled.map_limit() is not None and compiled.map_count() is not None


@pytest.mark.skipif(not LINUX_MAPS, reason="needs /proc/self/maps and vm.max_map_count (Linux)")
def test_map_count_is_the_number_of_mappings():
    with open("/proc/self/maps", encoding="ascii", errors="replace") as f:
        lines = len(f.readlines())
    assert abs(compiled.map_count() - lines) <= 8  # (the two reads are a moment apart)
    assert compiled.map_limit() > 1000


def test_compiled_programs_dropped_only_near_the_limit(monkeypatch):
    f = jax.jit(lambda x: x * 2 + 1)
    f(jnp.ones(3)).block_until_ready()
    assert f._cache_size() == 1
    monkeypatch.setattr(compiled, "map_limit", lambda: 100_000)
    monkeypatch.setattr(compiled, "map_count", lambda: 70_000)
    monkeypatch.setattr(compiled, "_next_check", 0.0)
    assert compiled.ensure_map_headroom() is None
    assert f._cache_size() == 1  # below 75 %: kept
    monkeypatch.setattr(compiled, "map_count", lambda: 90_000)
    assert compiled.ensure_map_headroom() is None  # counted just now: not again for 7 s
    monkeypatch.setattr(compiled, "_next_check", 0.0)
    note = compiled.ensure_map_headroom()
    assert note is not None and "90,000 memory mappings, 90% of the kernel's limit of 100,000" in note
    assert f._cache_size() == 0  # dropped: the next call compiles again
    assert float(f(jnp.ones(3))[0]) == 3.0
    monkeypatch.setattr(compiled, "map_limit", lambda: None)  # not Linux: nothing known, nothing done
    assert compiled.ensure_map_headroom() is None


CHILD = textwrap.dedent(
    """
    import ctypes, sys
    import nssjax, nssjax.synth as S
    from nssjax.compiled import map_count, map_limit

    for mm in (150.0, 125.0, 100.0):  # JAX's compiled programs of three sizes: ~220 mappings, dropped later
        nssjax.run(S.demo_volume(mm), throw=False)
    libc = ctypes.CDLL(None, use_errno=True)
    libc.mmap.restype = ctypes.c_void_p
    libc.mmap.argtypes = [ctypes.c_void_p, ctypes.c_size_t, ctypes.c_int, ctypes.c_int, ctypes.c_int, ctypes.c_long]
    k = 0
    while map_count() < map_limit() - 150:  # a long-lived process: all but 150 mappings taken (a new size needs ~220)
        for _ in range(min(1000, max(1, (map_limit() - 150 - map_count()) // 2))):
            prot = 1 if k % 2 else 3  # alternating protections: the kernel cannot merge them
            assert libc.mmap(None, 4096, prot, 0x22, -1, 0) not in (None, 2**64 - 1)
            k += 1
    res = nssjax.run(S.demo_volume(75.0), throw=False)  # a new size: its kernels compile now
    print("STATUS", res.status.name, "SKELETON", res.skeleton is not None)
    print("WARNED", any("vm.max_map_count" in w for w in res.warnings))
    """
)


@pytest.mark.skipif(not LINUX_MAPS, reason="needs /proc/self/maps and vm.max_map_count (Linux)")
def test_run_near_the_map_limit_compiles_instead_of_crashing():
    """Before the fix the child died (exit -11, SIGSEGV) with "LLVM compilation error: Cannot
    allocate memory"; now the frame runs, and its Result says why its kernels were compiled again."""
    r = subprocess.run([sys.executable, "-c", CHILD], capture_output=True, text=True, timeout=300)
    assert r.returncode == 0, f"exit {r.returncode}\n{r.stdout[-2000:]}\n{r.stderr[-3000:]}"
    assert "SKELETON True" in r.stdout and "WARNED True" in r.stdout, r.stdout
