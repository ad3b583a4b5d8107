"""Results: per-vehicle and network metrics, the travel-time bounds, class tables, the output
column table, paired comparisons and reports."""
