"""Demonstrations in: the canonical dataset, and readers/writers for recording formats.

Names are imported lazily, so ``blindsearch --help`` (which imports the CLI module of this
package) does not pay for pandas and pyarrow.
"""

from __future__ import annotations

import importlib
from typing import Any

_EXPORTS = {
    "Dataset": "blindsearch.ingest.dataset",
    "EpisodeRecord": "blindsearch.ingest.dataset",
    "read_dataset": "blindsearch.ingest.dataset",
    "write_dataset": "blindsearch.ingest.dataset",
    "read_motive_csv": "blindsearch.ingest.motive",
    "write_motive_csv": "blindsearch.ingest.motive",
    "read_mcap": "blindsearch.ingest.mcap_io",
    "write_mcap": "blindsearch.ingest.mcap_io",
    "read_table": "blindsearch.ingest.table",
    "load_transform": "blindsearch.ingest.transform",
    "RigidTransform": "blindsearch.ingest.transform",
    "Track": "blindsearch.ingest.track",
    "regularise": "blindsearch.ingest.track",
    "ingest_files": "blindsearch.ingest.files",
    "read_recording": "blindsearch.ingest.files",
    "export_dataset": "blindsearch.ingest.export",
    "summarize": "blindsearch.ingest.info",
}

__all__ = sorted(_EXPORTS)


def __getattr__(name: str) -> Any:
    if name in _EXPORTS:
        return getattr(importlib.import_module(_EXPORTS[name]), name)
    raise AttributeError(f"module 'blindsearch.ingest' has no attribute {name!r}")


def __dir__() -> list[str]:
    return __all__
