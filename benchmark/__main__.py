"""``python -m benchmark`` is the ``bench`` command."""

from benchmark.cli import main

# guarded: worker processes started with "spawn" import this module again and must not rerun the CLI
if __name__ == "__main__":
    main()
