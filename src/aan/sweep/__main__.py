"""``python -m aan.sweep ...``: the ``aan sweep`` commands without the main CLI (same options, same exit codes)."""

from .cli import sweep_app

if __name__ == "__main__":  # pragma: no cover
    sweep_app(prog_name="aan sweep")
