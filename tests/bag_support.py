"""Helpers shared by the tests/test_bag_*.py modules (no ROS needed)."""

from __future__ import annotations

from pathlib import Path

from mcap.stream_reader import StreamReader


def complete_chunk_messages(path: Path) -> list[bytes]:
    """Independent count: payloads in the complete chunks of a (possibly unfinished) file,
    read by the mcap package's stream reader up to where the writer died."""
    out: list[bytes] = []
    with path.open("rb") as fh:
        try:
            for record in StreamReader(fh, validate_crcs=True).records:
                if type(record).__name__ == "Message":
                    out.append(bytes(record.data))
        except Exception:  # the stream stops inside the chunk that was being written
            pass
    return out
