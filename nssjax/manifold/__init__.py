"""manifold stage."""
