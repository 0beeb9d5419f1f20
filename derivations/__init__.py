"""Derivation scripts (audit of the printed model) and independent references; not part of the library."""
