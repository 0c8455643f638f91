"""Output: derivation reports (text, JSON, Markdown) and the files of runs, written atomically."""
