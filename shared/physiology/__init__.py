"""Physiology: the beat's default parameters and their physical bounds."""
