"""The pipetopo command line: thin click commands over the library."""
