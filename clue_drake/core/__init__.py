"""Pure algorithms, one module per paper section. Nothing here imports pydrake."""
