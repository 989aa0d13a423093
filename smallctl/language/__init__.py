"""The language side of SMALL: the generated corpus, the language models, the prompts and the
chain of stages that turns constraint text into cost tables (condense, fine-tune, embed, judge,
precompute), with the pipeline that builds it."""
