"""Panorama stitching and exit detection."""
