"""Cubic-Hermite bases, quadrature, local-to-global maps and geometry kernels (numpy only)."""
