"""Fine-tuning that keeps what pre-training taught: named anchors added to SB3's training.

An anchor holds the policy near its start while the target algorithm trains, and
lets go as training goes on (issue "keep and improve"). Each one is a registered
component (:data:`ANCHORS`), chosen by name in ``TrainSettings.anchors`` and
attached to SB3's own ``learn`` as a callback, so the algorithms' training loops
stay SB3's.
"""

from __future__ import annotations

from dgac.finetuning.anchors import (
    ANCHORS,
    NO_ANCHORS,
    TAUGHT_OFF_POLICY_ANCHORS,
    TAUGHT_ON_POLICY_ANCHORS,
    Anchor,
    AnchorContext,
    DemoCloning,
    ExplorationStdWidening,
    FrozenActorWarmup,
    OffPolicyActorAnchor,
    StdScaledLearningRate,
    TaughtPolicyCloning,
    anchored_hyperparams,
    anchors_need_start,
    build_anchors,
    default_anchors,
    needs_demos,
    needs_taught,
    parse_anchor,
    std_lr_scale,
)

__all__ = [
    "ANCHORS",
    "NO_ANCHORS",
    "TAUGHT_OFF_POLICY_ANCHORS",
    "TAUGHT_ON_POLICY_ANCHORS",
    "Anchor",
    "AnchorContext",
    "DemoCloning",
    "ExplorationStdWidening",
    "FrozenActorWarmup",
    "OffPolicyActorAnchor",
    "StdScaledLearningRate",
    "TaughtPolicyCloning",
    "anchored_hyperparams",
    "anchors_need_start",
    "build_anchors",
    "default_anchors",
    "needs_demos",
    "needs_taught",
    "parse_anchor",
    "std_lr_scale",
]
