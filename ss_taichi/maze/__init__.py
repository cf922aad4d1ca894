"""The maze-navigation domain on the NumPy side: maze files, A*, the generator and evaluation glue."""
