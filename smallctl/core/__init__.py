"""The bottom layer: errors, atomic writes, hashing, artifacts, the workspace, memoisation,
constraints and the cost-table format that the language chain writes and the learners read."""
