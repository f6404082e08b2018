"""Identification: residuals, variable projection, per-record and global fits."""
