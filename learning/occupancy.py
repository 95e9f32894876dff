"""A second reader beside the encoder: each cell's occupancy, learnt from the robot's own action records.

The records settle every training image's cells (`learning.record_labels`: no state labels), so a small
CNN can learn to read the cells directly.  It sees the image at a finer size than the encoder (128 px)
and with the same camera jitter, and it errs where the latent reading does not: planning uses it to
accept an image that reads almost as well as two nodes when the cells say which (and refuses one whose
cells contradict its node).  A scikit-learn-style estimator: settings in `__init__`, `fit` returns self.
"""
from __future__ import annotations

import numpy as np

from core import defaults

ONNX_FILE = "occupancy.onnx"


def _net(n_cells: int, image_size: int, width: int, dropout: float):
    """Stride-2 convolutions down to 8x8 (16, 32, 64, 64 channels at 128 px), then two linear layers."""
    from torch import nn

    class CellReader(nn.Module):
        def __init__(self):
            super().__init__()
            layers, c_in, c_out, side = [], 3, width, image_size
            while side > 8:
                layers += [nn.Conv2d(c_in, c_out, 3, 2, 1, bias=False), nn.BatchNorm2d(c_out), nn.ReLU()]
                c_in, c_out, side = c_out, min(2 * c_out, 64), side // 2
            self.body = nn.Sequential(*layers, nn.Flatten(), nn.Dropout(dropout),
                                      nn.Linear(c_in * side * side, 128), nn.ReLU(), nn.Linear(128, n_cells))

        def forward(self, x):               # x: (B, 3, S, S) in [0, 1] -> one logit a cell
            return self.body((x - 0.5) * 4.0)

    return CellReader()


class OccupancyHead:
    """Per-cell occupancy probabilities of an image (one column a cell, 1 = occupied)."""

    def __init__(self, n_cells: int, image_size: int = defaults.OCCUPANCY_IMAGE_PX,
                 width: int = defaults.OCCUPANCY_WIDTH, epochs: int = defaults.OCCUPANCY_EPOCHS,
                 batch_size: int = 64, lr: float = 1e-3, dropout: float = 0.3, seed: int = 0, device: str = "cpu"):
        self.n_cells, self.image_size, self.width, self.epochs = n_cells, image_size, width, epochs
        self.batch_size, self.lr, self.dropout, self.seed, self.device = batch_size, lr, dropout, seed, device
        self.net = None

    def settings(self) -> dict:
        return {k: getattr(self, k) for k in ("n_cells", "image_size", "width", "epochs", "batch_size", "lr",
                                              "dropout", "seed")}

    def fit(self, images: np.ndarray, labels: np.ndarray, progress: bool = True) -> "OccupancyHead":
        """images (N, S, S, 3) uint8 at `image_size`; labels (N, n_cells) 1 / 0 / -1 unknown (left out)."""
        import torch
        from torch.nn.functional import binary_cross_entropy_with_logits
        from tqdm import tqdm
        from learning.augment import camera_jitter
        from learning.models.encode import to_tensor
        torch.manual_seed(self.seed)
        self.net = _net(self.n_cells, self.image_size, self.width, self.dropout).to(self.device)
        optimiser = torch.optim.Adam(self.net.parameters(), lr=self.lr)
        schedule = torch.optim.lr_scheduler.CosineAnnealingLR(optimiser, self.epochs)
        target = torch.from_numpy(np.asarray(labels, np.float32)).to(self.device)
        rng = np.random.default_rng(self.seed)
        bar = tqdm(range(self.epochs), desc="train occupancy head", unit="epoch", disable=not progress,
                   dynamic_ncols=True)
        for _ in bar:
            self.net.train()
            order = rng.permutation(len(images))
            for k in range(0, len(order), self.batch_size):
                batch = order[k:k + self.batch_size]
                if len(batch) < 2:
                    continue                # BatchNorm needs two
                x = camera_jitter(to_tensor(images[batch], self.device))
                y = target[batch]
                known = (y >= 0).float()
                loss = (binary_cross_entropy_with_logits(self.net(x), y.clamp(min=0), reduction="none") * known
                        ).sum() / known.sum().clamp(min=1)
                optimiser.zero_grad(set_to_none=True)
                loss.backward()
                optimiser.step()
            schedule.step()
            bar.set_postfix(loss=f"{loss.item():.3g}")
        self.net.cpu().eval()
        return self

    def predict_proba(self, images: np.ndarray) -> np.ndarray:
        import torch
        from learning.models.encode import to_tensor
        with torch.no_grad():
            return torch.sigmoid(self.net(to_tensor(images, "cpu"))).numpy()

    def save(self, folder) -> list[str]:
        """The head as ONNX, which planning runs through OpenCV without torch.  The weights live in that file
        only (ONNX is plain protobuf: nothing is unpickled), which keeps the shipped defaults small."""
        import warnings
        from pathlib import Path
        import torch
        folder = Path(folder)
        with warnings.catch_warnings():     # the TorchScript exporter warns that a newer one exists
            warnings.simplefilter("ignore")
            torch.onnx.export(self.net, torch.zeros(1, 3, self.image_size, self.image_size), str(folder / ONNX_FILE),
                              dynamo=False, input_names=["image"], output_names=["logits"], opset_version=17,
                              dynamic_axes={"image": {0: "n"}, "logits": {0: "n"}})
        return [ONNX_FILE]


class OnnxOccupancy:
    """A run's exported occupancy head through OpenCV's DNN module: `predict_proba` without torch."""

    def __init__(self, path, image_size: int):
        import cv2
        self.dnn = cv2.dnn.readNetFromONNX(str(path))
        self.image_size = image_size

    def predict_proba(self, images: np.ndarray) -> np.ndarray:
        self.dnn.setInput(np.ascontiguousarray(images.transpose(0, 3, 1, 2), dtype=np.float32) / np.float32(255.0))
        logits = np.asarray(self.dnn.forward(), np.float64)
        return 1.0 / (1.0 + np.exp(-logits))


def read_cells(head, rgbs: list[np.ndarray]) -> tuple[list[str], np.ndarray]:
    """Square images of any size -> (each one's occupancy as a state string, its confidence in [0, 1]).

    The confidence is the least sure cell's: 2 |p - 0.5|, so 0.5 means every cell at p <= 0.25 or >= 0.75."""
    from learning.models.encode import model_input
    p = head.predict_proba(np.stack([model_input(rgb, head.image_size) for rgb in rgbs]))
    cells = ["".join("1" if v > 0.5 else "0" for v in row) for row in p]
    return cells, np.abs(p - 0.5).min(axis=1) * 2.0
