"""Atomic file writes, for scripts and notebooks that keep results a run resumes from.

The writers dgac itself uses: each writes to a temporary file beside the target
and renames it over the target, so a process killed mid-write leaves the old file
(or none), never half of a new one, and a full disk is a one-line
:class:`dgac.DgacError` that leaves the target as it was::

    from dgac.io import write_json

    write_json("results/Hopper-v5/seed0.json", {"env_id": "Hopper-v5", "seed": 0})
"""

from __future__ import annotations

from dgac._io import atomic_path, write_json, write_text

__all__ = ["atomic_path", "write_json", "write_text"]
