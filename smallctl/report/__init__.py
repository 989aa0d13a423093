"""Reports: figures, tables and claim verdicts from training runs and sweeps (``smallctl report``).

:mod:`~smallctl.report.runs` reads run and sweep folders; :mod:`~smallctl.report.figures`
draws the learning curves (the paper's Figure 3 layout); :mod:`~smallctl.report.tables` the
final-evaluation and ablation tables (Table 1's layout); :mod:`~smallctl.report.claims` tests
the paper's claims; :mod:`~smallctl.report.costmodel` scores the cost model behind the runs;
:mod:`~smallctl.report.markdown` writes ``report.md``; :mod:`~smallctl.report.provenance`
records the commit and command that made a result.
"""
