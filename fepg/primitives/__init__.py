"""Dynamic movement primitives as controlled SDEs (DESIGN.md §5).

Not implemented yet: this subpackage is reserved for the point and limit-cycle
attractors of the primitives issue. It exports nothing.
"""

__all__: list[str] = []
