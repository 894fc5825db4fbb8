"""The one rule of every compiled (numba) kernel: its on-disk cache is keyed on the contents of its sources.

numba's ``cache=True`` revalidates a cached function against the stamp of the function's own file only.
A kernel that calls a compiled function of another file, or reads a constant of another module (numba
freezes globals into the machine code), would go on running the old code after that other file
changed. So no kernel module uses ``numba.njit`` directly: each one takes its ``njit`` from a
:class:`KernelCache` built from its own file and the project modules it calls or reads globals from::

    from . import model
    from capacity_core.kernel_cache import KernelCache
    KERNEL_CACHE = KernelCache(__file__, model)
    njit = KERNEL_CACHE.njit          # numba.njit's arguments, cache=True as usual

and its cache lives in ``<base>/<key>/``, ``key`` a SHA-256 of the contents of every one of those files
(a dependency that is itself a kernel module brings its own sources: the rule is transitive). Any
change to any of them is a new directory, so a fresh compile; nothing is ever loaded stale. ``base`` is
``NUMBA_CACHE_DIR`` (the workspace sets ``capacity_ws/build/numba_cache``), else
``$XDG_CACHE_HOME/capacity_kernels`` (``~/.cache``). ``test/core/test_kernel_cache.py`` checks that every
kernel module of ``src/`` follows the rule and that a changed callee in another file is seen.
"""
import contextlib
import hashlib
import os
from pathlib import Path

__all__ = ['KernelCache', 'cache_base']


def cache_base():
    """The directory the keyed caches live in (``NUMBA_CACHE_DIR``, else a per-user cache directory)."""
    base = os.environ.get('NUMBA_CACHE_DIR')
    if base:
        return Path(base)
    return Path(os.environ.get('XDG_CACHE_HOME') or Path.home() / '.cache') / 'capacity_kernels'


class KernelCache:
    """The keyed cache of one kernel module: ``KernelCache(__file__, *dependencies)``.

    ``dependencies``: the modules (objects) whose compiled functions or globals the kernels use; a
    kernel module among them (one with a ``KERNEL_CACHE``) contributes all of its sources.
    """

    def __init__(self, module_file, *dependencies):
        sources = {Path(module_file).resolve()}
        for dep in dependencies:
            cache = getattr(dep, 'KERNEL_CACHE', None)
            sources.update(cache.sources if isinstance(cache, KernelCache) else {Path(dep.__file__).resolve()})
        self.sources = tuple(sorted(sources))
        digest = hashlib.sha256()
        for path in self.sources:
            digest.update(path.name.encode() + b'\0' + path.read_bytes() + b'\0')
        self.key = digest.hexdigest()[:20]
        self.directory = cache_base() / self.key

    @contextlib.contextmanager
    def _in_directory(self):
        from numba.core import config

        previous = config.CACHE_DIR
        config.CACHE_DIR = str(self.directory)   # read when numba binds a function's cache (at decoration)
        try:
            yield
        finally:
            config.CACHE_DIR = previous

    def njit(self, *args, **options):
        """``numba.njit`` (same arguments) with the function's cache in this module's keyed directory."""
        import numba

        if len(args) == 1 and callable(args[0]) and not isinstance(args[0], str):   # bare @njit
            return self.njit(**options)(args[0])

        def decorate(fn):
            with self._in_directory():
                return numba.njit(*args, **options)(fn)

        return decorate
