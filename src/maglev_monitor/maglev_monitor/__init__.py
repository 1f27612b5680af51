"""Monitoring, diagnostics and plotting for the maglev simulation."""
