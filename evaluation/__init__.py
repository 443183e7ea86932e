"""Scoring of flights and of light: photometry, renders, lighting and safety metrics."""
