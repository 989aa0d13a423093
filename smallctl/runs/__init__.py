"""One run end to end: its env and cost model resolved, trained, checkpointed, logged and
evaluated. Joins the language chain's tables to the learners."""
