"""The persistent compilation cache (nssjax.cache): a second process finds the first one's kernels;
the caller's own JAX cache, the off switch and an unusable folder are respected."""

from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path

import jax
import pytest

from nssjax.cache import MIN_COMPILE_SECONDS, cache_folder, enable_compilation_cache

# A fresh process: enable the cache (nssjax.cache's defaults, the folder from NSSJAX_CACHE_DIR), count
# JAX's persistent-cache events while one Isomap of a 50 mm standing body compiles and runs.
PROBE = """
import json
from jax import monitoring
counts = {}
monitoring.register_event_listener(lambda event, **kw: counts.__setitem__(event, counts.get(event, 0) + 1))
from nssjax.cache import enable_compilation_cache
folder = enable_compilation_cache()
import nssjax.synth as S
from nssjax.manifold.isomap import isomap
isomap(S.synthesize(S.standing(), 50.0).volumes[0])
print(json.dumps({"folder": None if folder is None else str(folder), "counts": counts}))
"""


def _probe(env_extra: dict[str, str]) -> dict:
    env = {k: v for k, v in os.environ.items() if k not in ("JAX_COMPILATION_CACHE_DIR", "NSSJAX_CACHE")}
    env.update(env_extra)
    out = subprocess.run([sys.executable, "-c", PROBE], env=env, capture_output=True, text=True, timeout=300)
    assert out.returncode == 0, out.stderr[-3000:]
    return json.loads(out.stdout.strip().splitlines()[-1])


def _entries(folder: Path) -> set[str]:
    return {p.name for p in folder.iterdir() if p.name.endswith("-cache")} if folder.is_dir() else set()


def test_a_second_process_finds_the_first_ones_kernels(tmp_path):
    folder = tmp_path / "nssjax-cache"
    first = _probe({"NSSJAX_CACHE_DIR": str(folder)})
    assert first["folder"] == str(folder)
    written = _entries(folder)
    c1 = first["counts"]
    assert c1.get("/jax/compilation_cache/cache_hits", 0) == 0
    assert c1.get("/jax/compilation_cache/cache_misses", 0) == len(written) > 0  # compiled, then written
    second = _probe({"NSSJAX_CACHE_DIR": str(folder)})
    c2 = second["counts"]
    assert c2.get("/jax/compilation_cache/cache_hits", 0) == len(written)  # every kernel read back
    assert c2.get("/jax/compilation_cache/cache_misses", 0) == 0  # none compiled again
    assert _entries(folder) == written


def test_the_default_folder_honours_the_environment(monkeypatch, tmp_path):
    monkeypatch.delenv("NSSJAX_CACHE_DIR", raising=False)
    monkeypatch.setenv("HOME", str(tmp_path / "home"))
    monkeypatch.delenv("XDG_CACHE_HOME", raising=False)
    assert cache_folder() == tmp_path / "home" / ".cache" / "nssjax" / "jax"
    monkeypatch.setenv("XDG_CACHE_HOME", str(tmp_path / "xdg"))
    assert cache_folder() == tmp_path / "xdg" / "nssjax" / "jax"
    monkeypatch.setenv("XDG_CACHE_HOME", "relative/ignored")  # the XDG spec: relative paths are invalid
    assert cache_folder() == tmp_path / "home" / ".cache" / "nssjax" / "jax"
    monkeypatch.setenv("NSSJAX_CACHE_DIR", str(tmp_path / "mine"))
    assert cache_folder() == tmp_path / "mine"


@pytest.fixture
def no_jax_cache():
    """This process's JAX cache unset for one test (tests/conftest.py sets one), restored after."""
    names = (
        "jax_compilation_cache_dir",
        "jax_persistent_cache_min_compile_time_secs",
        "jax_compilation_cache_max_size",
    )
    saved = {n: getattr(jax.config, n) for n in names}
    jax.config.update("jax_compilation_cache_dir", None)
    try:
        yield
    finally:
        for n, v in saved.items():
            jax.config.update(n, v)


def test_the_callers_own_jax_cache_is_left_alone(monkeypatch, tmp_path):
    mine = jax.config.jax_compilation_cache_dir  # tests/conftest.py's
    assert mine
    monkeypatch.setenv("NSSJAX_CACHE_DIR", str(tmp_path / "nssjax"))
    assert enable_compilation_cache() == Path(mine)
    assert enable_compilation_cache(tmp_path / "explicit") == Path(mine)
    assert jax.config.jax_compilation_cache_dir == mine
    assert not (tmp_path / "nssjax").exists() and not (tmp_path / "explicit").exists()


def test_the_jax_environment_variable_counts_as_the_callers_cache(monkeypatch, tmp_path, no_jax_cache):
    monkeypatch.setenv("JAX_COMPILATION_CACHE_DIR", str(tmp_path / "jaxenv"))
    assert enable_compilation_cache(tmp_path / "nssjax") == tmp_path / "jaxenv"
    assert jax.config.jax_compilation_cache_dir is None and not (tmp_path / "nssjax").exists()


def test_enable_sets_the_folder_off_switches_and_an_unusable_folder(monkeypatch, tmp_path, no_jax_cache):
    monkeypatch.delenv("JAX_COMPILATION_CACHE_DIR", raising=False)
    monkeypatch.setenv("NSSJAX_CACHE", "off")
    assert enable_compilation_cache(tmp_path / "a") is None and jax.config.jax_compilation_cache_dir is None
    monkeypatch.delenv("NSSJAX_CACHE")
    assert enable_compilation_cache(tmp_path / "a", enabled=False) is None
    assert not (tmp_path / "a").exists()
    blocker = tmp_path / "a-file"
    blocker.write_text("not a folder")
    with pytest.warns(RuntimeWarning, match="no compilation cache"):
        assert enable_compilation_cache(blocker / "cache") is None
    assert jax.config.jax_compilation_cache_dir is None
    assert enable_compilation_cache(tmp_path / "b") == tmp_path / "b"
    assert jax.config.jax_compilation_cache_dir == str(tmp_path / "b") and (tmp_path / "b").is_dir()
    assert jax.config.jax_persistent_cache_min_compile_time_secs == MIN_COMPILE_SECONDS


def test_a_kernel_left_without_its_access_time_does_not_stop_the_writes(tmp_path):
    # a process that shared the folder without a size limit (or died between JAX's two writes)
    # leaves KEY-cache without KEY-atime; with the limit, JAX's eviction pass then failed every write
    # (jax-ml/jax#39880): the probe compiled its kernels and wrote none of them
    pytest.importorskip("filelock")
    folder = tmp_path / "nssjax-cache"
    folder.mkdir()
    (folder / "jit_left_behind-0123-cache").write_bytes(b"x" * 64)
    first = _probe({"NSSJAX_CACHE_DIR": str(folder)})
    written = _entries(folder) - {"jit_left_behind-0123-cache"}
    assert first["counts"].get("/jax/compilation_cache/cache_misses", 0) == len(written) > 0
    assert (folder / "jit_left_behind-0123-atime").read_bytes() == (0).to_bytes(8, "little")  # least recently used
    second = _probe({"NSSJAX_CACHE_DIR": str(folder)})
    assert second["counts"].get("/jax/compilation_cache/cache_hits", 0) == len(written)
