"""Shared pytest configuration: headless matplotlib for every test."""

import os

os.environ.setdefault("MPLBACKEND", "Agg")
