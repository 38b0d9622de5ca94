"""``python -m benchmark`` is the ``bench`` command."""

import sys

# guarded: worker processes started with "spawn" import this module again and must not rerun the CLI
if __name__ == "__main__":
    try:
        from benchmark.cli import main
    except KeyboardInterrupt:  # Ctrl-C while the command is still loading: nothing was done yet
        print("interrupted", file=sys.stderr)
        sys.exit(130)
    main()
