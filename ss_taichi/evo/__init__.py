"""NumPy-side evolution: genomes, scorers, selection. Imports and tests without Taichi."""
