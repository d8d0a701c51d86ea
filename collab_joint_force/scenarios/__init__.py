"""Declarative scenarios of the demo: spec (YAML), runner (closed loop), score (bag -> metrics),
report (table, report.md, metrics.json, plots)."""
