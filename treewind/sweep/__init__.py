"""`treewind sweep`: many runs from one base config and axes of values, on Dask.

spec: the sweep file and its expansion into runs; task: one run (simulate + analyze)
as a Dask task; engine: the cluster, the index (sweep.json) and the table (sweep.csv).
"""
