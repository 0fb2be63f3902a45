"""sequence stage."""
