"""The paper's encoders (PCA, the ResNet AE family, the Siamese pair) and raw pixels; `make` builds one
from its configuration, `encode` turns images into latents the same way for training and planning."""
