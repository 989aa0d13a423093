"""One thin typer module per CLI command: parse options, call a stage, print the result."""
