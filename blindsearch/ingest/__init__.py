"""Demonstrations in: the canonical dataset, and readers/writers for recording formats."""

from blindsearch.ingest.dataset import Dataset, EpisodeRecord, read_dataset, write_dataset

__all__ = ["Dataset", "EpisodeRecord", "read_dataset", "write_dataset"]
