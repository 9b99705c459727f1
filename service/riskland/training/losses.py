"""The training loss: class-weighted cross-entropy that also reads set labels (label_sets.py)."""

from __future__ import annotations

import torch
from torch.nn import functional as F

from riskland.perception.encodings import IGNORE
from riskland.training.label_sets import LABEL_SETS


def set_aware_cross_entropy(logits: torch.Tensor, target: torch.Tensor, weight: torch.Tensor) -> torch.Tensor:
    """Class-weighted cross-entropy where a target of LABEL_SETS costs −log of its members'
    summed probability (weight 1); IGNORE costs nothing. With no set labels in `target` this is
    `F.cross_entropy(logits, target, weight=weight, ignore_index=IGNORE)` exactly."""
    in_set = {label: target == label for label in LABEL_SETS}
    if not any(bool(mask.any()) for mask in in_set.values()):
        return F.cross_entropy(logits, target, weight=weight, ignore_index=IGNORE)
    plain = target.clone()
    for mask in in_set.values():
        plain[mask] = IGNORE
    kept = plain != IGNORE
    pixel_weight = weight[plain.clamp(max=len(weight) - 1)] * kept
    total = F.cross_entropy(logits, plain, weight=weight, ignore_index=IGNORE, reduction="sum")
    count = pixel_weight.sum()
    log_p = F.log_softmax(logits, dim=1)
    for label, mask in in_set.items():
        members = torch.tensor([int(c) for c in LABEL_SETS[label]])
        member_log_p = torch.logsumexp(log_p.index_select(1, members), dim=1)
        total = total - member_log_p[mask].sum()
        count = count + mask.sum()
    return total / count.clamp(min=1)
