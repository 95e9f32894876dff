"""Images -> latent encodings, the same way for training, evaluation and planning."""
from __future__ import annotations

import numpy as np


def model_input(rgb: np.ndarray, size: int) -> np.ndarray:
    """A square uint8 image resized as the training images were (INTER_AREA when shrinking), (size, size, 3)."""
    import cv2
    if rgb.shape[0] == size:
        return rgb
    interpolation = cv2.INTER_AREA if rgb.shape[0] > size else cv2.INTER_LINEAR
    return cv2.resize(rgb, (size, size), interpolation=interpolation)


def to_tensor(images: np.ndarray, device):
    import torch
    # contiguous NCHW: a permuted (channels-last) input crashed oneDNN convolutions with 8 channels
    return torch.from_numpy(images).to(device).permute(0, 3, 1, 2).contiguous().float().div_(255.0)


def encode(model, images: np.ndarray, device=None, batch: int = 256) -> np.ndarray:
    """(N, S, S, 3) uint8 -> (N, latent_dim) float32."""
    if model.net is None:
        return model.encode(images).astype(np.float32)
    import torch
    device = device or next(model.net.parameters()).device
    model.net.eval()
    with torch.no_grad():
        out = [model.net.encode(to_tensor(images[k:k + batch], device)).cpu().numpy()
               for k in range(0, len(images), batch)]
    return np.concatenate(out).astype(np.float32)


ONNX_FILE = "encoder.onnx"      # in a run folder: the encoder alone, for planning without torch


def export_onnx(model, image_size: int, path) -> bool:
    """Write the model's encoder as ONNX (False for a model without a network: PCA, raw pixels).

    Planning then encodes through OpenCV's DNN module and never imports torch (~1.8 s of every plan)."""
    if model.net is None:
        return False
    import copy
    import warnings
    import torch

    class _Encoder(torch.nn.Module):
        def __init__(self, net):
            super().__init__()
            self.net = net

        def forward(self, x):
            return self.net.encode(x)

    encoder = _Encoder(copy.deepcopy(model.net).cpu()).eval()
    with warnings.catch_warnings():     # the TorchScript exporter warns that a newer one exists
        warnings.simplefilter("ignore")
        torch.onnx.export(encoder, torch.zeros(1, 3, image_size, image_size), str(path), dynamo=False,
                          input_names=["image"], output_names=["z"], opset_version=17,
                          dynamic_axes={"image": {0: "n"}, "z": {0: "n"}})
    return True


class OnnxEncoder:
    """A run's exported encoder run by OpenCV's DNN module: `encode` as the torch model's, without torch."""
    net = None          # what `encode` looks for: no torch network here

    def __init__(self, path):
        import cv2
        self.dnn = cv2.dnn.readNetFromONNX(str(path))

    def encode(self, images: np.ndarray) -> np.ndarray:
        """(N, S, S, 3) uint8 -> (N, latent_dim), the pixels scaled to [0, 1] as `to_tensor` does."""
        self.dnn.setInput(np.ascontiguousarray(images.transpose(0, 3, 1, 2), dtype=np.float32) / np.float32(255.0))
        return np.asarray(self.dnn.forward(), np.float32)
