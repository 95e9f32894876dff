"""The worlds: task rules (pure Python), world numbers, the Panda model, object shapes, the one Drake
builder, observations and rendering, PNG I/O.  Imports only `core`."""
