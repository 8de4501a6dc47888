"""``python -m matforge``: the same command line as ``matforge``."""

from matforge.cli.main import run

if __name__ == "__main__":
    run()
