"""The POLVAD identification experiment (paper section 4): rig series, their loader, the
fuzzy Takagi-Sugeno ARX model (Eqs. 20-22) and its identification."""
