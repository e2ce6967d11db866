"""Repository-wide pytest set-up: notebooks run in their fast mode unless told otherwise."""

import os

os.environ.setdefault("FEPG_FAST", "1")
os.environ.setdefault("MPLBACKEND", "Agg")
