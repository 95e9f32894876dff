"""The training configuration of a run: every hyperparameter, its default read from `core.defaults`.

`core.defaults.TRAINING` holds each default with the paper's value beside it;
where the paper's value is far too slow on a 2-core CPU ours is faster and
the paper's stays one flag away.
"""
from __future__ import annotations

from dataclasses import asdict, dataclass, field, fields

from core.defaults import TRAINING, training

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
    # the roadmap
    min_cluster_size: int = training("min_cluster_size")
    min_samples: int | None = None     # HDBSCAN min_samples; None: = min_cluster_size (HDBSCAN's default)
    cluster_selection: str = "eom"     # HDBSCAN cluster_selection_method, "eom" or "leaf"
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
        """Refuse, before any work, settings no training can run with (plain words, no CLI flags)."""
        import math
        from core.errors import BadInput
        whole = {"latent dimension": self.latent_dim, "batch size": self.batch_size, "epochs": self.epochs,
                 "minimum cluster size": self.min_cluster_size, "minimum edge support": self.min_edge_support,
                 "channels": self.channels, "base channels": self.base_channels}
        for name, value in whole.items():
            if value is not None and value < 1:
                raise BadInput(f"the {name} must be at least 1, not {value}")
        if self.min_cluster_size < 2:
            raise BadInput(f"the minimum cluster size must be at least 2 (HDBSCAN), not {self.min_cluster_size}")
        if self.image_size < 16:
            raise BadInput(f"the input image size must be at least 16 px, not {self.image_size}")
        if self.stages is not None and not 1 <= self.stages <= 8:
            raise BadInput(f"the ResNet stages must be 1 to 8, not {self.stages}")
        if self.stages is not None and 2 ** self.stages > self.image_size:
            raise BadInput(f"{self.stages} ResNet stages need an input of at least {2 ** self.stages} px, "
                           f"not {self.image_size}")
        positive = {"learning rate": self.lr, "temperature": self.tau, "radius scale": self.radius_scale}
        if self.d_m is not None:
            positive["margin d_m"] = self.d_m
        for name, value in positive.items():
            if not (math.isfinite(value) and value > 0):
                raise BadInput(f"the {name} must be a positive number, not {value}")
        for name, value in {"beta": self.beta, "alpha": self.alpha, "gamma": self.gamma}.items():
            if not (math.isfinite(value) and value >= 0):
                raise BadInput(f"{name} must be a number of 0 or more, not {value}")
        if not (math.isfinite(self.warmup) and 0 <= self.warmup <= 1):
            raise BadInput(f"the warm-up share must be between 0 and 1, not {self.warmup}")
        if self.augment < 0 or self.seed < 0:
            raise BadInput("the augmentation and the seed must be 0 or more")
        if self.cluster_selection not in ("eom", "leaf"):
            raise BadInput(f"the cluster selection must be eom or leaf, not {self.cluster_selection!r}")
        if self.min_samples is not None and self.min_samples < 1:
            raise BadInput(f"HDBSCAN min_samples must be at least 1, not {self.min_samples}")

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
