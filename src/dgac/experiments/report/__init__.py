"""``dgac report``: the result files of a grid as REPORT.md, its tables and its figures."""
