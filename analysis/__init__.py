"""Analysis of fleet results: benchmark tables now; Monte Carlo aggregates and reports later.

Kept apart from the core package: it may import pandas and matplotlib lazily.
"""

from __future__ import annotations

from analysis.tables import markdown_table, percentile

__all__ = ["markdown_table", "percentile"]
