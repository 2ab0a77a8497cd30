"""Control laws, one module each: pure functions over batched arrays."""

from formation.control.ll import ll_control, ll_lengths, lpsi_control
from formation.control.vr import vr_sliding, vr_tracking

__all__ = ["ll_control", "ll_lengths", "lpsi_control", "vr_sliding", "vr_tracking"]
