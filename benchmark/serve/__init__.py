"""The challenge server (``bench serve``): teams upload over HTTP, worker processes score with
``bench leaderboard``'s code and cache, and the board is the leaderboard's own record.

Rooms: :mod:`~benchmark.serve.config` (settings, where the state lives), :mod:`~benchmark.serve.db`
(tables, the database lock), :mod:`~benchmark.serve.teams` (tokens), :mod:`~benchmark.serve.uploads`
(streamed, capped, content-addressed), :mod:`~benchmark.serve.intake` (limits, the checker, the row),
:mod:`~benchmark.serve.queue` and :mod:`~benchmark.serve.pool` (the workers),
:mod:`~benchmark.serve.board` and :mod:`~benchmark.serve.pages` (what is shown),
:mod:`~benchmark.serve.app` (the routes) and :mod:`~benchmark.serve.run` (uvicorn). It needs the
``serve`` extra; it sits above the library, beside :mod:`benchmark.report`, whose formats it uses.
"""
