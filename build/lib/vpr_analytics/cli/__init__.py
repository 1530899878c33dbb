"""The `vpr` command line: a thin layer over the library."""
