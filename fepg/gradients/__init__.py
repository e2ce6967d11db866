"""Policy-gradient estimators (DESIGN.md §3, §4, §6).

Not implemented yet: this subpackage is reserved for the Girsanov, free-energy
and signed-derivative estimators of later issues. It exports nothing.
"""

__all__: list[str] = []
