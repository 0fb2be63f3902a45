"""Pictures: volumes, intrinsic spaces, skeleton curves (matplotlib)."""
