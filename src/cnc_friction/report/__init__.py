"""The report: report.md, its tables and figures, the bag."""
