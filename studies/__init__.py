"""Studies over datasets, on dask: the classifier comparison (thesis ch. 4), active
recognition from every starting pair (ch. 5), and one design request run to its files."""
