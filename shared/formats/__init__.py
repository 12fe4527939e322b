"""Readers and writers of other programs' file formats (CMISS/OpenCMISS EX)."""
