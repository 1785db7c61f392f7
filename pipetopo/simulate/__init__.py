"""The mission simulator: layouts, routes, rendering and writing."""
