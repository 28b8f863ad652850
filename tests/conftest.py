import gc
import os
import sys

import pytest

# Every test runs in llvm_ad_rgb on the CPU.
os.environ.setdefault("MI_GEMS_VARIANT", "llvm_ad_rgb")

import mi_gems  # noqa: E402,F401  (libLLVM, variant, plugin registration)
import mitsuba as mi  # noqa: E402

try:     # property tests draw the same examples on every run (no example database)
    from hypothesis import settings as _hyp_settings
    _hyp_settings.register_profile("mi_gems", derandomize=True, database=None)
    _hyp_settings.load_profile("mi_gems")
except ImportError:  # pragma: no cover
    pass


@pytest.fixture(autouse=True)
def _llvm_variant():
    if mi.variant() != "llvm_ad_rgb":
        mi_gems.set_variant("llvm_ad_rgb")
    yield
    # Free the scenes a test dropped before the next one renders. Mitsuba's Python plugins
    # sit in reference cycles, so a dropped scene lives until the garbage collector runs, and
    # Dr.Jit traces the emitters/BSDFs of every live scene into each render's virtual calls:
    # without this, which stale instances a kernel contains depends on GC timing. With Dr.Jit
    # 1.5 one such mix of instances made the LLVM backend emit a callable twice ("invalid
    # redefinition of function", an abort) in about one full run in three.
    gc.collect()


@pytest.fixture
def cache_tmp(tmp_path, monkeypatch):
    """A private reference cache for harness tests."""
    d = tmp_path / "cache"
    monkeypatch.setenv("MI_GEMS_CACHE", str(d))
    return d


def run_cli(*args, env=None, cwd=None, timeout=300):
    """Run the installed ``mi-gems`` entry point in a subprocess."""
    import subprocess
    exe = os.path.join(os.path.dirname(sys.executable), "mi-gems")
    e = dict(os.environ)
    if env:
        e.update(env)
    return subprocess.run([exe, *args], capture_output=True, text=True, env=e, cwd=cwd,
                          timeout=timeout)
