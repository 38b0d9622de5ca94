"""Rendering the leaderboard and the shift-severity ladder: CSV, JSON, Markdown, rich tables, figures and one
static HTML page. Nothing here computes a figure: every number comes from the records of
:mod:`benchmark.leaderboard` and :mod:`benchmark.ladder`."""
