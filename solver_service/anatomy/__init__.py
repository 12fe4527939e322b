"""Anatomical targets from scaffoldmaker's human heart scaffolds, and the fits of our templates to them."""
