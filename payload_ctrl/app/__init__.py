"""The payload-ctrl process: one loop owning all I/O around the sans-I/O core."""
