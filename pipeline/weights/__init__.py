"""Shipped weights for the embedded default (see README.md in this folder for how each was produced)."""
