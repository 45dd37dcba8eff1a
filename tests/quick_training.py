"""The training the model-folder tests share: expert-only epochs on three flights (seconds)."""

from __future__ import annotations

from irl.config import TrainConfig

QUICK = TrainConfig(epochs=2, warmup_epochs=2, stage_two_epochs=0, max_train_flights=3)
