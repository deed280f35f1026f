"""Data shipped with the package: the thesis's tables (``thesis_tables.csv``) — every
numeric table of Wang (2014) that a model result can be compared with, transcribed one
value a row (table, case, quantity, value, unit, note)."""

from importlib import resources

__all__ = ["thesis_tables_csv"]


def thesis_tables_csv() -> str:
    """The text of ``thesis_tables.csv``."""
    return resources.files(__name__).joinpath("thesis_tables.csv").read_text("utf-8")
