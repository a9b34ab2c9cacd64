"""Scoring detections on DSEC-MOD exactly as the paper does (ACT protocol): frame mAP and video mAP.

`evaluate` takes per-frame detections or K-frame tubelets (`predictions`) and label sets; `dsecmod eval` is its
command. See docs/evaluation.md.
"""

from typing import TYPE_CHECKING, Any

if TYPE_CHECKING:
    from dsecmod.evaluation.scoring import EvalResult, evaluate

__all__ = ["EvalResult", "evaluate"]


def __getattr__(name: str) -> Any:
    """`EvalResult` and `evaluate` are imported on first use, so the light modules here stay light."""
    if name in __all__:
        from dsecmod.evaluation import scoring as module

        return getattr(module, name)
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")
