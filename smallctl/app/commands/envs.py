"""``smallctl envs``: list the registered env ids."""

from __future__ import annotations

import typer
from rich.table import Table

from smallctl.envs import registered_envs


def envs(ctx: typer.Context) -> None:
    """List the registered env ids with a one-line description each."""
    table = Table(title="smallctl environments (make them with smallctl.envs.make(id))")
    table.add_column("id", style="bold")
    table.add_column("family")
    table.add_column("batched")
    table.add_column("description")
    for spec in registered_envs():
        table.add_row(spec.id, spec.family, "numpy" if spec.batched_entry_point else "loop", spec.description)
    ctx.obj.console.print(table)
