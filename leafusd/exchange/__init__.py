"""File formats, one module per format. Loaders return plain arrays and dicts."""
