"""Command implementations for ``python -m ss_taichi.run``; one module per command."""
