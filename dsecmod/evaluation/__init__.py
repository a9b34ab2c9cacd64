"""Scoring detections on DSEC-MOD exactly as the paper does (ACT protocol): frame mAP and video mAP.

`evaluate` takes per-frame detections or K-frame tubelets (`predictions`) and label sets; `dsecmod eval` is its
command. See docs/evaluation.md.
"""

from dsecmod.evaluation.evaluate import EvalResult, evaluate

__all__ = ["EvalResult", "evaluate"]
