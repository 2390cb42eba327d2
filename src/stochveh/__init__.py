"""stochveh — stochastic ground-vehicle simulation.

One deterministic vehicle + terrain model goes in; a stochastic ensemble of runs comes out,
simulated in parallel, stored in ``results.zarr`` and post-processed into envelopes, plots,
exports, fatigue, sensitivity and reliability figures.
"""

import os as _os


def _numba_cache_dir() -> None:
    """Point numba's on-disk cache at a folder keyed by the package's sources.

    numba's ``cache=True`` checks a cached kernel against its own source file only, not against
    the kernels it calls: after an update of a shared kernel (say the soil force element) a cached
    caller would keep the old code. Keying the cache folder by the size and mtime of every source
    file of the package makes any change start a fresh cache. Set NUMBA_CACHE_DIR to override.
    """
    if "NUMBA_CACHE_DIR" in _os.environ:
        return
    import hashlib
    from pathlib import Path

    root = Path(__file__).resolve().parent
    h = hashlib.sha256()
    for p in sorted(root.rglob("*.py")):
        st = p.stat()
        h.update(f"{p.relative_to(root)}:{st.st_size}:{st.st_mtime_ns};".encode())
    base = Path(_os.environ.get("XDG_CACHE_HOME", Path.home() / ".cache")) / "stochveh"
    here = base / f"numba-{h.hexdigest()[:16]}"
    if not here.exists():
        _prune_numba_caches(base)
    _os.environ["NUMBA_CACHE_DIR"] = str(here)
    import sys

    if "numba" in sys.modules:  # imported before us (a test file, a notebook): numba read its config
        from numba.core import config  # at import, so make it read NUMBA_CACHE_DIR again

        config.reload_config()


def _prune_numba_caches(base, keep: int = 4, max_age_days: float = 14.0) -> list:
    """Remove the kernel caches of earlier sources: every ``numba-*`` folder in ``base`` that was
    last written more than ``max_age_days`` ago, except the ``keep`` most recent. Each source
    change starts a new folder (above), so without this a developer's cache grows by a few MB per
    edit. Runs only when a new folder is about to be made; a folder another process still uses
    was written recently and is kept. Returns the folders removed."""
    import shutil
    import time

    try:
        olds = [(p.stat().st_mtime, p) for p in base.glob("numba-*") if p.is_dir()]
    except OSError:
        return []
    olds.sort(reverse=True)
    cutoff = time.time() - max_age_days * 86400.0
    gone = []
    for mtime, p in olds[keep:]:
        if mtime < cutoff:
            shutil.rmtree(p, ignore_errors=True)
            gone.append(p)
    return gone


_numba_cache_dir()

def __getattr__(name: str):
    """``__version__`` on first use: importlib.metadata's lookup (about 30 ms) is paid only by the
    commands that record or print the version, not by every import (PEP 562)."""
    if name == "__version__":
        from importlib.metadata import PackageNotFoundError, version

        try:
            v = version("stochveh")
        except PackageNotFoundError:  # running from a source tree without installation
            v = "0.0.0+src"
        globals()["__version__"] = v
        return v
    raise AttributeError(f"module 'stochveh' has no attribute {name!r}")


def open_study(path):
    """Open a study folder's results as an ``xarray.Dataset`` (dims ``run``, ``time``)."""
    from .results.store import open_study as _open

    return _open(path)


__all__ = ["__version__", "open_study"]
