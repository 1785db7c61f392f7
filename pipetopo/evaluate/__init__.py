"""Evaluation of maps against surveyed layouts."""
