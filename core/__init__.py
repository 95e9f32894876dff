"""The lowest layer: defaults and typed errors that every other layer reads; it imports nothing of ours."""
