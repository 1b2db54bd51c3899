"""Small shared helpers: atomic file writes and CLI error handling."""
