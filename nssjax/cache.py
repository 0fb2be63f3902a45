"""A persistent compilation cache for users: compile each kernel once per machine, not once per process.

Every new process compiles nssjax's kernels again (a model fit alone ~20 s with Levenberg-Marquardt,
against 0.4 s per fit after). :func:`enable_compilation_cache` points JAX's persistent compilation
cache at a folder that later processes, and the workers of a batch on one machine, read back.

Where: ``path``, else ``$NSSJAX_CACHE_DIR``, else ``$XDG_CACHE_HOME/nssjax/jax`` (default
``~/.cache/nssjax/jax``). ``NSSJAX_CACHE=0`` (or ``off``, ``false``, ``no``) turns it off. A caller
who configured JAX's own cache (``jax.config.jax_compilation_cache_dir`` or the
``JAX_COMPILATION_CACHE_DIR`` environment variable) keeps it: nothing is changed.

Importing nssjax never changes JAX's configuration: the command line (``nssjax.cli.main``) and the
batch workers (``nssjax.batch``) call this function; a library user may call it too.
"""

from __future__ import annotations

import importlib.util
import os
import warnings
from pathlib import Path

__all__ = [
    "CACHE_DIR_ENV",
    "CACHE_SWITCH_ENV",
    "MAX_BYTES",
    "MIN_COMPILE_SECONDS",
    "cache_folder",
    "enable_compilation_cache",
]

CACHE_DIR_ENV = "NSSJAX_CACHE_DIR"
CACHE_SWITCH_ENV = "NSSJAX_CACHE"
_OFF = {"0", "off", "false", "no"}

MIN_COMPILE_SECONDS = 0.0
"""Every kernel is written, however fast it compiled: JAX's default (1 s) left 14 of the 22 kernels of a
20-frame ``nssjax run`` at 50 mm out of the cache, and a warm run compiled them again (0.9 s of its 6 s)."""


MAX_BYTES = 2 * 1024**3
"""With the ``filelock`` package installed, the folder is kept under this size (least recently used
kernels evicted), and JAX then locks each read and write: processes sharing the folder never read a
kernel half written. Without it JAX neither evicts nor locks (a torn read is a warning and a compilation)."""


def cache_folder() -> Path:
    """The folder nssjax's cache uses when no path is given: ``$NSSJAX_CACHE_DIR``, else
    ``$XDG_CACHE_HOME/nssjax/jax``, else ``~/.cache/nssjax/jax``."""
    env = os.environ.get(CACHE_DIR_ENV)
    if env:
        return Path(env).expanduser()
    xdg = os.environ.get("XDG_CACHE_HOME")
    base = Path(xdg).expanduser() if xdg and Path(xdg).is_absolute() else Path.home() / ".cache"
    return base / "nssjax" / "jax"


def _jax_cache_dir() -> str | None:
    """The cache folder the caller configured for JAX itself, or None."""
    import jax

    return jax.config.jax_compilation_cache_dir or os.environ.get("JAX_COMPILATION_CACHE_DIR") or None


def enable_compilation_cache(path: str | os.PathLike | None = None, *, enabled: bool = True) -> Path | None:
    """Turn on JAX's persistent compilation cache in nssjax's cache folder; returns the folder JAX
    caches into now, or None when there is no persistent cache.

    Leaves JAX alone (and returns the caller's folder) when JAX's own cache is configured; does
    nothing (None) when ``enabled`` is False or ``NSSJAX_CACHE=0``; warns and returns None when the
    folder cannot be created (a read-only home), so that a run goes on without the cache.
    Call it before the first compilation: JAX reads the setting when it first compiles.
    """
    import jax

    if not enabled or os.environ.get(CACHE_SWITCH_ENV, "").strip().lower() in _OFF:
        return None
    own = _jax_cache_dir()
    if own:
        return Path(own)
    folder = Path(path).expanduser() if path is not None else cache_folder()
    try:
        folder.mkdir(parents=True, exist_ok=True)
        if not os.access(folder, os.W_OK):
            raise PermissionError(f"{folder} is not writable")
    except OSError as exc:
        warnings.warn(
            f"nssjax: no compilation cache ({exc}); every process compiles again. Set {CACHE_DIR_ENV} to a "
            f"writable folder, or {CACHE_SWITCH_ENV}=0 to silence this",
            RuntimeWarning,
            stacklevel=2,
        )
        return None
    jax.config.update("jax_compilation_cache_dir", str(folder))
    jax.config.update("jax_persistent_cache_min_compile_time_secs", MIN_COMPILE_SECONDS)
    if importlib.util.find_spec("filelock") is not None:
        _mend_orphans(folder)
        jax.config.update("jax_compilation_cache_max_size", MAX_BYTES)
    return folder


def _mend_orphans(folder: Path) -> int:
    """Give every kernel file without its access-time file (``KEY-cache`` without ``KEY-atime``) one
    that marks it least recently used; returns how many were mended.

    With a size limit, JAX reads every entry's access time before it writes a new kernel; one
    missing access time makes every write fail (a warning per kernel, jax-ml/jax#39880, fixed after
    0.10). Such entries are left by a process that shared the folder without a size limit (JAX
    without ``filelock``, a caller's own configuration) or was killed between the two writes. Done
    under the folder's lock, the one JAX takes around its reads and writes.
    """
    import filelock

    orphans = 0
    try:
        with filelock.FileLock(str(folder / ".lockfile"), timeout=10):
            for entry in folder.glob("*-cache"):
                atime = folder / (entry.name.removesuffix("-cache") + "-atime")
                if not atime.exists():
                    atime.write_bytes((0).to_bytes(8, "little"))
                    orphans += 1
    except (OSError, filelock.Timeout) as exc:  # the run goes on; JAX warns per kernel it cannot write
        warnings.warn(
            f"nssjax: could not check the compilation cache in {folder} ({exc})", RuntimeWarning, stacklevel=3
        )
    return orphans
