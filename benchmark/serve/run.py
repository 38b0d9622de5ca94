"""Running the server: the database lock held for its life, the application under uvicorn."""

from __future__ import annotations

import logging

from benchmark.serve.config import ServerConfig


def serve(config: ServerConfig, host: str = "127.0.0.1", port: int = 8000) -> None:
    """Serve ``config``'s challenge on ``host:port`` until interrupted (SIGINT or SIGTERM).

    Raises:
        BenchmarkError: the database is served by another process, or a phase's ground truth, the
            challenge folder or the database cannot be opened.
    """
    import uvicorn

    from benchmark.errors import BenchmarkError
    from benchmark.serve.app import create_app
    from benchmark.serve.db import server_lock

    if not config.challenge_dir.is_dir():
        raise BenchmarkError(f"challenge folder {config.challenge_dir} does not exist (bench challenge prepare --out)")
    if not config.phases:
        raise BenchmarkError("a challenge server needs at least one phase")
    for phase in config.phases:
        if not phase.ground_truth.is_file():
            raise BenchmarkError(f"ground truth {phase.ground_truth} of phase {phase.name!r} does not exist")
    logging.basicConfig(level=logging.INFO, format="%(asctime)s %(levelname)s %(name)s %(message)s")
    with server_lock(config.database_url()):
        app = create_app(config)
        uvicorn.run(app, host=host, port=port, log_level="info", timeout_graceful_shutdown=10)
