"""Reading finished runs: summaries and paired comparisons (``summary``), their statistics (``stats``),
``report.md`` with plots (``report``) and videos re-played from a run's config (``videos``).

Everything here reads a run folder's rows; nothing reads live env state.
"""
