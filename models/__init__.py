"""The MJCF models, installed as the data package `tasks.models` (a regular package, so its files are real paths)."""
