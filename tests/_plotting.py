"""Helpers shared by the plotting tests: PNGs are written and checked to be non-trivial."""

MIN_PNG_BYTES = 10_000  # an empty 100-dpi figure is ~2-5 kB


def save(fig, path):
    """Write ``fig`` to ``path`` and check the PNG is not (nearly) empty."""
    fig.savefig(path, dpi=80)
    assert path.exists()
    assert path.stat().st_size > MIN_PNG_BYTES, path.stat().st_size
    return path
