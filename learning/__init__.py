"""Learning from images: dataset collection and reading, the encoders (`learning.models`), training,
the run folder (`learning.run`, the one owner of every file of a run), the Latent Space Roadmap and its
one path search, node descriptions, the paper's metrics and comparison.  Imports `core` and `scenes`."""
