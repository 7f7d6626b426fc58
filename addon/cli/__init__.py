"""The command line: its verbs (``commands``), sweeps, batches and Dask clusters.

It sits above the rest of ``addon`` and below nothing but the root package: nothing else in
``addon`` imports it, and it imports no operator or panel.
"""
