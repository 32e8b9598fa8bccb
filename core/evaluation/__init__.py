"""Measurements of the paper's claims: mesh independence, noise robustness, child order."""
