"""Frequency-domain analysis of runs: Welch spectra, transparency (Z_t against Z_e) and Z-width."""
