"""The training configuration of a run: every hyperparameter, its default read from `core.defaults`.

`core.defaults.TRAINING` holds each default with the paper's value beside it;
where the paper's value is far too slow on a 2-core CPU ours is faster and
the paper's stays one flag away.
"""
from __future__ import annotations

from dataclasses import asdict, dataclass, field, fields

from core.defaults import TRAINING, training
from core.errors import BadInput

MODELS = ("pca", "ae", "beta-vae", "pc-ae", "pc-vae", "pc-siamese", "ce-siamese")
TABLE_ROWS = ("raw",) + MODELS          # "raw": the paper's "-" row, raw observations without a model
AUTOENCODERS = ("ae", "beta-vae", "pc-ae", "pc-vae")
SIAMESE = ("pc-siamese", "ce-siamese")
PAPER = TRAINING                        # name: (our default, the paper's value, what it is)


@dataclass
class TrainConfig:
    model: str
    latent_dim: int = training("latent_dim")
    image_size: int = training("image_size")
    epochs: int | None = None          # None: the model's default (epochs_siamese / epochs_autoencoder)
    batch_size: int = training("batch_size")
    lr: float = training("lr")
    seed: int = 0
    augment: int = 0
    device: str = "auto"
    # AE / VAE family
    stages: int | None = None          # None: stages_box for the box tasks, stages_shelf for the shelf
    base_channels: int = training("base_channels")
    beta: float = training("beta")
    alpha: float = training("alpha")
    gamma: float = training("gamma")
    warmup: float = training("warmup")
    d_m: float | None = None           # None: auto (PC-AE/PC-VAE: measured; PC-Siamese: d_m_siamese)
    # Siamese family
    channels: int = training("channels")
    pool: int | None = None            # Siamese final max-pool; None: 7 x image_size / 256 (the paper's 7 at 256 px)
    tau: float = training("tau")
    latent_relu: bool = training("latent_relu")
    record_labels: bool = training("record_labels")
    jitter: bool = training("jitter")
    occupancy_head: bool = training("occupancy_head")
    # the roadmap
    min_cluster_size: int = training("min_cluster_size")
    min_samples: int | None = None     # HDBSCAN min_samples; None: = min_cluster_size (HDBSCAN's default)
    cluster_selection: str = training("cluster_selection")   # "records" (roadmap.py), or HDBSCAN's "eom" / "leaf"
    min_edge_support: int = training("min_edge_support")
    deterministic_actions: bool = training("deterministic_actions")
    radius_scale: float = training("radius_scale")
    extra: dict = field(default_factory=dict)

    def resolved(self, task: str) -> "TrainConfig":
        """Fill the per-model and per-task defaults, so config.json says exactly what ran."""
        c = TrainConfig(**asdict(self))
        if c.epochs is None:
            c.epochs = training("epochs_siamese") if c.model in SIAMESE else (
                1 if c.model in ("pca", "raw") else training("epochs_autoencoder"))
        if c.stages is None:
            c.stages = training("stages_shelf") if task == "shelf_arrangement" else training("stages_box")
        if c.d_m is None and c.model == "pc-siamese":
            c.d_m = training("d_m_siamese")
        return c

    def check(self) -> None:
        """Refuse, before any work, settings no training can run with (plain words; `field` names the flag)."""
        from core import checks
        checks.one_of(self.model, TABLE_ROWS, "model", "model")
        for name, what in (("latent_dim", "latent dimension"), ("batch_size", "batch size"), ("epochs", "epochs"),
                           ("min_edge_support", "minimum edge support"), ("channels", "channels"),
                           ("base_channels", "base channels"), ("min_samples", "HDBSCAN min_samples")):
            checks.whole_at_least(getattr(self, name), 1, name, what)
        checks.whole_at_least(self.min_cluster_size, 2, "min_cluster_size", "minimum cluster size (HDBSCAN)")
        checks.whole_between(self.image_size, 16, 1024, "image_size", "input image size in px")
        checks.whole_at_least(self.augment, 0, "augment", "augmentation")
        checks.whole_at_least(self.seed, 0, "seed", "seed")
        if self.stages is not None:
            checks.whole_between(self.stages, 1, 8, "stages", "number of ResNet stages")
            if 2 ** self.stages > self.image_size:
                raise BadInput(f"{self.stages} ResNet stages need an input of at least {2 ** self.stages} px, "
                               f"not {self.image_size}", "image_size")
        for name, what in (("lr", "learning rate"), ("tau", "temperature"), ("radius_scale", "radius scale"),
                           ("d_m", "margin d_m")):
            checks.positive(getattr(self, name), name, what)
        for name in ("beta", "alpha", "gamma"):
            checks.non_negative(getattr(self, name), name, name)
        checks.between(self.warmup, 0.0, 1.0, "warmup", "warm-up share")
        checks.one_of(self.cluster_selection, ("eom", "leaf", "records"), "cluster_selection", "cluster selection")
        checks.one_of(self.device, ("auto", "cpu", "cuda"), "device", "device")
        if self.device == "cuda":
            import torch
            if not torch.cuda.is_available():
                raise BadInput("no CUDA device here", "device")

    def to_dict(self) -> dict:
        return asdict(self)

    @classmethod
    def from_dict(cls, d: dict) -> "TrainConfig":
        names = {f.name for f in fields(cls)}
        return cls(**{k: v for k, v in d.items() if k in names})


def ramp(epoch: int, epochs: int, warmup: float) -> float:
    """0 -> 1 linearly over the first `warmup` share of training (the LSR paper's schedule shape).

    Epoch 0 of a ramp of k epochs gets 1/k, so the final value is reached at the
    end of the ramp; `warmup` 0 gives the final value from the start.
    """
    if warmup <= 0:
        return 1.0
    return min(1.0, (epoch + 1) / max(1.0, warmup * epochs))
