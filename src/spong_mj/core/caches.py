"""Where spong_mj keeps its on-disk caches (exported programs, Riccati solutions), and the installed
versions that key them."""

from __future__ import annotations

import functools
from pathlib import Path

FOLDER = "spong_mj-programs"  # inside JAX's persistent compilation cache folder


@functools.lru_cache(maxsize=None)
def package_version(name: str) -> str:
    """The installed version of a distribution ('none' where it is not installed), read once (a few ms)."""
    from importlib.metadata import PackageNotFoundError, version

    try:
        return version(name)
    except PackageNotFoundError:
        return "none"


def default_folder() -> Path | None:
    """`spong_mj-programs` inside JAX's persistent compilation cache folder, None when that cache is off
    (the commands and `gain_map` turn it on: `use_compile_cache`).  Where JAX is not imported, nothing has set
    that cache but JAX_COMPILATION_CACHE_DIR, which JAX reads when it is imported: a MuJoCo C run imports no JAX."""
    folder = _jax_cache_folder()
    return Path(folder) / FOLDER if folder else None


def _jax_cache_folder() -> str | None:
    """JAX's persistent compilation cache folder: its setting, or where JAX is not imported yet the environment
    variable it will read (nothing else can have set it)."""
    import os
    import sys

    jax = sys.modules.get("jax")
    return jax.config.jax_compilation_cache_dir if jax is not None else os.environ.get("JAX_COMPILATION_CACHE_DIR")


def use_compile_cache(enabled: bool = True) -> str | None:
    """Turn on JAX's persistent compilation cache (the commands' set-up, and `gain_map`'s unless
    compile_cache=False), so a repeated run loads its compiled programs instead of compiling them: in
    $SPONG_MJ_COMPILE_CACHE or ~/.cache/spong_mj/jax; SPONG_MJ_COMPILE_CACHE=off (or enabled False) leaves
    JAX as it is, and so does a cache folder the user chose (jax_compilation_cache_dir already set).
    Returns the folder in use, or None.  A process-wide JAX setting: it stays on after the call.  Where JAX
    is not imported yet (a MuJoCo C run needs none), it is set in JAX's environment variables, which JAX reads
    when it is imported (and subprocesses inherit)."""
    import os
    import sys

    setting = os.environ.get("SPONG_MJ_COMPILE_CACHE", "")
    if not enabled or setting.lower() in ("off", "0", "no", "none"):
        return None
    chosen = _jax_cache_folder()
    if chosen and not setting:
        return chosen  # the user's own choice
    jax = sys.modules.get("jax")
    folder = setting or os.path.join(os.environ.get("XDG_CACHE_HOME") or os.path.expanduser("~/.cache"),
                                     "spong_mj", "jax")
    if jax is None:
        os.environ["JAX_COMPILATION_CACHE_DIR"] = folder
        os.environ["JAX_PERSISTENT_CACHE_MIN_COMPILE_TIME_SECS"] = "0"  # a small map's programs too
        return folder
    jax.config.update("jax_compilation_cache_dir", folder)
    jax.config.update("jax_persistent_cache_min_compile_time_secs", 0.0)
    return folder
