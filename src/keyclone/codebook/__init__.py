"""Key-pose codebook: groups of similar poses, each with an ID and a centroid.

Agglomerative clustering (scipy) of key poses in joint space cut at a tolerance in
degrees builds the first groups; afterwards a new pose goes to the nearest group
within the tolerance or opens a new group. Groups are never renumbered and their
centroids never move once stored actions refer to them.

This package is a pure core: it never opens files or databases (the library
stores the centroids in its ``groups`` table).
"""

from .codebook import (
    Codebook,
    CodebookConfig,
    build_codebook,
    chebyshev_deg,
)

__all__ = ["Codebook", "CodebookConfig", "build_codebook", "chebyshev_deg"]
