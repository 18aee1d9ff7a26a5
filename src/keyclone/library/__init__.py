"""The robot's memory: an SQLite action library with a duplicate check.

``Library.open(path)`` creates or opens a library; ``memorize`` stores a whole
demonstration (choosing its own storage key poses), ``add_keyposes`` stores key poses
already chosen; both refuse an action the library already knows. ``get`` returns what a
replay commands, always inside the Table 6 limits.

Never moves a robot and never opens a socket.
"""

from .dedupe import PAPER_MATCH, MatchConfig
from .store import SCHEMA_VERSION, AddResult, Library, LibraryConfig, StoredAction
from .tracks import TrackConfig

__all__ = [
    "AddResult",
    "Library",
    "LibraryConfig",
    "MatchConfig",
    "PAPER_MATCH",
    "SCHEMA_VERSION",
    "StoredAction",
    "TrackConfig",
]
