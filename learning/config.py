"""Every hyperparameter of every model, with the paper's value beside our default.

Where the paper's value is far too slow on a 2-core CPU we choose a faster
default and say so (README, "Learning"): the paper's value stays one flag away.
"""
from __future__ import annotations

from dataclasses import asdict, dataclass, field, fields

MODELS = ("pca", "ae", "beta-vae", "pc-ae", "pc-vae", "pc-siamese", "ce-siamese")
TABLE_ROWS = ("raw",) + MODELS          # "raw": the paper's "-" row, raw observations without a model
AUTOENCODERS = ("ae", "beta-vae", "pc-ae", "pc-vae")
SIAMESE = ("pc-siamese", "ce-siamese")

# name: (our default, the paper's value, what it is)
PAPER = {
    "latent_dim": (12, 12, "latent dimension, all models"),
    "image_size": (64, 256, "input side in px (images are resized with area averaging)"),
    "epochs_autoencoder": (30, 500, "epochs of AE, beta-VAE, PC-AE, PC-VAE"),
    "base_channels": (8, None, "channels of the ResNet's first stage, doubling per stage (not stated in the paper)"),
    "epochs_siamese": (40, 100, "epochs of PC-Siamese and CE-Siamese"),
    "batch_size": (64, 64, "tuples a batch (AE/VAE in the paper; ours for all)"),
    "beta": (2.0, 2.0, "final beta of beta-VAE and PC-VAE (the appendix also says 1.5)"),
    "alpha": (100.0, 100.0, "final weight of the PC loss in PC-AE"),
    "gamma": (2500.0, 2500.0, "final weight of the PC loss in PC-VAE"),
    "d_m_siamese": (0.5, 0.5, "PC-Siamese minimum action-pair distance"),
    "tau": (0.1, None, "NT-Xent temperature (not stated in the paper; one of SimCLR's values)"),
    "min_edge_support": (1, 1, "action pairs a roadmap edge needs; 2 removed BM_st's shortcut edges as well as "
                                "deterministic_actions at 10000-20000 tuples but cut most edges at 2500"),
    "deterministic_actions": (True, False, "of a node's edges with the same recorded action keep only the best "
                                           "supported (BM_st, 20000 tuples: c_e 0.97 -> 1.00, % any 81 -> 99.5)"),
    "radius_scale": (2.5, None, "refusal radius of a node / the 95th percentile of its members' distances to its "
                            "centre (2.0 refused 1 % of BS_f's own holdout images)"),
    "latent_relu": (False, True, "ReLU on the Siamese latent (the paper's FC(x4, 12, relu)); it collapses NT-Xent"),
}


@dataclass
class TrainConfig:
    model: str
    latent_dim: int = 12
    image_size: int = 64
    epochs: int | None = None          # None: the model's default (see PAPER)
    batch_size: int = 64
    lr: float = 1e-3
    seed: int = 0
    augment: int = 0
    device: str = "auto"
    # AE / VAE family
    stages: int | None = None          # None: 4 for the box tasks, 6 for the shelf (the paper's larger ResNet)
    base_channels: int = 8
    beta: float = 2.0
    alpha: float = 100.0
    gamma: float = 2500.0
    warmup: float = 0.3                # share of epochs over which beta, alpha, gamma ramp up from 0
    d_m: float | None = None           # None: auto (PC-AE/PC-VAE: measured; PC-Siamese: 0.5)
    # Siamese family
    channels: int = 16
    pool: int | None = None            # Siamese final max-pool; None: 7 x image_size / 256 (the paper's 7 at 256 px)
    tau: float = 0.1
    latent_relu: bool = False          # the paper's FC(x4, 12, relu): --latent-relu (see PAPER)
    min_cluster_size: int = 5          # HDBSCAN m of the roadmap (paper: 5 in simulation, 2 real data)
    min_samples: int | None = None     # HDBSCAN min_samples; None: = min_cluster_size (HDBSCAN's default)
    cluster_selection: str = "eom"     # HDBSCAN cluster_selection_method, "eom" or "leaf"
    min_edge_support: int = 1          # action pairs a roadmap edge needs (the paper's 1; see PAPER)
    deterministic_actions: bool = True  # of a node's edges with the same recorded action keep the best supported
    radius_scale: float = 2.5          # refusal radius of a node: this x the 95th percentile of its members' distances
    extra: dict = field(default_factory=dict)

    def resolved(self, task: str) -> "TrainConfig":
        """Fill the per-model and per-task defaults, so config.json says exactly what ran."""
        c = TrainConfig(**asdict(self))
        if c.epochs is None:
            c.epochs = PAPER["epochs_siamese"][0] if c.model in SIAMESE else (
                1 if c.model in ("pca", "raw") else PAPER["epochs_autoencoder"][0])
        if c.stages is None:
            c.stages = 6 if task == "shelf_arrangement" else 4
        if c.d_m is None and c.model == "pc-siamese":
            c.d_m = PAPER["d_m_siamese"][0]
        return c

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
