"""The log: MCAP writing (CDR messages, zstd chunks), in-memory logs, and reading logs back."""
