"""Reading recorded trials back: reports, comparisons, figures, renders, CSV and MCAP export,
and the import of trials recorded elsewhere. Kept empty: matplotlib and numpy are imported by
the modules that need them only.
"""
