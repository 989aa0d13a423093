"""The pipeline's logic: functions from input artifacts to output artifacts, usable without the CLI."""
