"""Worked examples: study cases built from the library's parts, outside the core."""
