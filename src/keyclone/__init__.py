"""keyclone: teach a humanoid robot by demonstration.

Pipeline: source -> kinematics -> keypose -> codebook -> library -> link -> robot.
Each stage is a subpackage; see docs/architecture.md.
"""

import os
import tempfile

__version__ = "0.1.0"


def _writable(path: str) -> bool:
    try:
        os.makedirs(path, exist_ok=True)
        tempfile.TemporaryFile(dir=path).close()
        return True
    except OSError:
        return False


def _ensure_numba_cache() -> None:
    """Give numba's on-disk cache a writable folder when neither the install nor the user's cache folder is one.

    The compiled kernels are cached (``cache=True``) next to the source or in ``~/.cache/numba``; a service account
    with a read-only install and no writable home (HOME=/nonexistent) would otherwise fail at import with numba's
    "no locator available". Then the cache goes to a per-user folder in the temp directory. An explicit
    ``NUMBA_CACHE_DIR`` is always kept.
    """
    if os.environ.get("NUMBA_CACHE_DIR"):
        return
    if _writable(os.path.join(os.path.dirname(os.path.abspath(__file__)), "__pycache__")):
        return
    user = os.path.join(os.environ.get("XDG_CACHE_HOME") or os.path.expanduser("~/.cache"), "numba")
    if _writable(user):
        return
    os.environ["NUMBA_CACHE_DIR"] = os.path.join(tempfile.gettempdir(), f"keyclone-numba-{os.getuid()}")


_ensure_numba_cache()
