"""The workspace folder: where smallctl keeps memoised results, artifacts and runs.

Chosen with the global ``--workspace DIR`` option or the ``SMALLCTL_WORKSPACE`` variable;
the default is ``./smallctl-workspace``.
"""

from __future__ import annotations

import os
from dataclasses import dataclass
from pathlib import Path

from smallctl.core.errors import ConfigError

DEFAULT_WORKSPACE = Path("smallctl-workspace")
WORKSPACE_VARIABLE = "SMALLCTL_WORKSPACE"


@dataclass(frozen=True)
class Workspace:
    """A workspace folder and its fixed layout.

    Attributes:
        root: The workspace folder itself.
    """

    root: Path

    @property
    def cache(self) -> Path:
        """Memoised model answers and embeddings (a diskcache folder)."""
        return self.root / "cache"

    @property
    def artifacts(self) -> Path:
        """Stage outputs, as Parquet files."""
        return self.root / "artifacts"

    @property
    def runs(self) -> Path:
        """Training runs, one self-describing folder each."""
        return self.root / "runs"

    @property
    def models(self) -> Path:
        """Converted and fine-tuned models."""
        return self.root / "models"

    def ensure(self) -> Workspace:
        """Create the workspace's folders if they are missing; return self."""
        if self.root.exists() and not self.root.is_dir():
            raise ConfigError(f"workspace {self.root} is a file, not a folder", "pass another --workspace DIR")
        for folder in (self.cache, self.artifacts, self.runs, self.models):
            folder.mkdir(parents=True, exist_ok=True)
        return self


def resolve_workspace(option: Path | None) -> Workspace:
    """The workspace from ``--workspace``, else ``$SMALLCTL_WORKSPACE``, else the default."""
    if option is not None:
        return Workspace(option)
    from_env = os.environ.get(WORKSPACE_VARIABLE)
    return Workspace(Path(from_env) if from_env else DEFAULT_WORKSPACE)
