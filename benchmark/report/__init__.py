"""Rendering the leaderboard and the shift-severity ladder: CSV, JSON, Markdown, rich tables, figures and one
static HTML page. Nothing here computes a figure: every number comes from the records of
:mod:`benchmark.leaderboard` (the ladder's included), each shown with the one number format of
:mod:`benchmark.report.display`."""
