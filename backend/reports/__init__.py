"""Printable reports of the history (HTML with inline SVG, no external resources)."""
