"""Writing outputs: the output folder's layout and atomic file writes."""
