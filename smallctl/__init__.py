"""smallctl: safe multi-agent RL with natural-language constraints (SMALL and LaMaSafe)."""

__version__ = "0.1.0"
