"""The constraint families: the envs that share constraint sets, a finetune corpus and language models."""

from __future__ import annotations

from typing import Literal

Family = Literal["grid", "goal"]
"""LaMaSafe-Grid's envs, or LaMaSafe-Goal's."""
