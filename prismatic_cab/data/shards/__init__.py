"""Webdataset tar shards of event-centred crop segments: building, indexing and random access."""
