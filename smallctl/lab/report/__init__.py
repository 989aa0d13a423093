"""Reports: figures, tables and claim verdicts from training runs and sweeps (``smallctl report``).

:mod:`~smallctl.lab.report.runs` reads run and sweep folders; :mod:`~smallctl.lab.report.figures`
draws the learning curves (the paper's Figure 3 layout); :mod:`~smallctl.lab.report.tables` the
final-evaluation and ablation tables (Table 1's layout); :mod:`~smallctl.lab.report.claims` tests
the paper's claims; :mod:`~smallctl.lab.report.costmodel` scores the cost model behind the runs;
:mod:`~smallctl.lab.report.markdown` writes ``report.md``; :mod:`~smallctl.lab.report.provenance`
records the commit and command that made a result.
"""
