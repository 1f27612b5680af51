"""Ride quality: guideway irregularity and the car body's response to it."""
