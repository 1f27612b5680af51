"""Maglev vehicle physics simulation."""
