"""The bundled RENet reference model (PyTorch): E-TMA, dual ResNet encoders, fusion modules, MOC heads, targets,
losses, decoding to tubelets, checkpoints. See docs/model.md."""

from dsecmod.model.registry import MODELS, build_model

__all__ = ["MODELS", "build_model"]
