"""Reports: tables, figures and markdown."""
